# @package _global_
# Table V (tab:ablation): DELTA and its three ablations at 26x16 with the standard curriculum,
# seeds 0-4 -> 20 runs in runs/ablation/.
#   python -m deltaloco.train -m +sweep=ablation
defaults:
  - common/multirun
  - _self_

train:
  runs_dir: runs/ablation

hydra:
  sweeper:
    params:
      encoder: delta,delta_no_scout,delta_no_adaptive_patch,delta_fixed_sampling
      map: std
      curriculum: standard
      seed: range(0,5)
