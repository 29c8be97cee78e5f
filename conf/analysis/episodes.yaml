# @package _global_
# python -m deltaloco.analysis.episodes run=<run dir | checkpoint> [key=value ...]: how a checkpoint's
# training episodes end (travel vs the success rule, failures, per terrain); out= a new per-episode CSV.
defaults:
  - checkpoint
  - _self_

steps: 450            # policy steps to roll out
deterministic: false  # the action mean instead of samples
