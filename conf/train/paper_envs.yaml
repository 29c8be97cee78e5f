# @package _global_
# The paper's parallelism: 200 parallel environments (delta-paper.tex, Policy Learning). The paper does
# not give the rollout length; 400 steps is one full 4.0 s episode per env and iteration (the
# raisimGymTorch convention of the RAIBO2 framework the paper follows; our assumption): 80,000 samples
# per iteration, close to the default's 4096 x 24 = 98,304. See docs/training.md "Parallel environments".
defaults:
  - default
  - _self_

env:
  num_envs: 200
train:
  runner:
    num_steps_per_env: 400
