# @package _global_
# Table I (tab:sim) and the runs Table IV (tab:generalization) evaluates: MLP, AME and DELTA at 26x16
# with the standard curriculum, seeds 0-4 -> 15 runs in runs/main/<encoder>-26x16-standard-s<seed>/.
#   python -m deltaloco.train -m +sweep=main        (python -m deltaloco.sweep main --dry-run to preview)
defaults:
  - common/multirun
  - _self_

train:
  runs_dir: runs/main

hydra:
  sweeper:
    params:
      encoder: mlp,ame,delta
      map: std
      curriculum: standard
      seed: range(0,5)
