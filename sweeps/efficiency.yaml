# @package _global_
# Table III (tab:efficiency) timing runs: AME and DELTA at 26x16 and 41x25, seeds 0-4 -> 20 runs in
# runs/efficiency/. Only the mean iteration time is wanted, so these are SHORT runs: 200 iterations,
# no evaluation (train.evaluator: null). Their policies are not trained: never mix runs/efficiency into
# the success-rate tables (build those from runs/main etc.). Time all rows on one kind of card.
#   python -m deltaloco.train -m +sweep=efficiency
defaults:
  - common/multirun
  - _self_

train:
  runs_dir: runs/efficiency
  # iterations 0 and 199 checkpoint and are excluded from the mean: 198 timed iterations per run
  max_iterations: 200
  evaluator: null

hydra:
  sweeper:
    params:
      encoder: ame,delta
      map: std,high
      curriculum: standard
      seed: range(0,5)
