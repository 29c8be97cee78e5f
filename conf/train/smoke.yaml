# @package _global_
# Two short iterations: a quick end-to-end check (< 1 min on a CPU, where the env default is a handful
# of envs; on a GPU add env.num_envs=4).
defaults:
  - default
  - _self_

train:
  max_iterations: 2
  runs_dir: runs/smoke
  evaluator: null            # a stage-10 evaluation is a full 4 s episode: too long for a smoke run
  runner:
    num_steps_per_env: 8
    save_interval: 1
    algorithm:
      num_learning_epochs: 1
      num_mini_batches: 2
