# @package _global_
# Table II (tab:fine): AME and DELTA at 26x16 and 41x25 trained with the fine-grained curriculum
# (terrain set with half-radius stepping stones), seeds 0-4 -> 20 runs in runs/fine/.
#   python -m deltaloco.train -m +sweep=fine
defaults:
  - common/multirun
  - _self_

train:
  runs_dir: runs/fine

hydra:
  sweeper:
    params:
      encoder: ame,delta
      map: std,high
      curriculum: fine
      seed: range(0,5)
