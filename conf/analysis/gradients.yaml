# @package _global_
# python -m deltaloco.analysis.gradients run=<run dir | checkpoint> [key=value ...]: which PPO loss term
# shapes which parameters, and how far one step moves the policy (KL); out= a new JSON report.
defaults:
  - checkpoint
  - _self_

lr: []   # learning rates to measure one step's KL at, besides the checkpoint's, e.g. lr=[1e-4,1e-3]
