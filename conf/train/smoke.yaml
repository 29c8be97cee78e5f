# @package _global_
# Two short iterations: a quick end-to-end check (< 1 min on a CPU, where the env default is a handful
# of envs; on a GPU add env.num_envs=4).
defaults:
  - default
  - _self_

train:
  max_iterations: 2
  runs_dir: runs/smoke
  eval_interval: 2           # one evaluation, after the last iteration
  runner:
    num_steps_per_env: 8
    save_interval: 1
    algorithm:
      num_learning_epochs: 1
      num_mini_batches: 2
