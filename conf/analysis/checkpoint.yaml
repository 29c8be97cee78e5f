# @package _global_
# The keys of every checkpoint diagnostic (analysis/episodes.yaml, analysis/gradients.yaml): the run's
# training env rebuilt on `envs` environments around the checkpoint's policy (analysis/checkpoint_runner.py).
run: ???          # run directory (its latest checkpoint) or <run>/checkpoints/model_<it>.pt
iteration: null   # that checkpoint of the run directory (null: the latest)
envs: 64          # environments
device: cpu       # cpu or cuda
seed: 0
out: null         # a new file to write (never overwritten; null: print only)
set: {}           # overrides of the run's config, e.g. 'set.terrain.pit_depth=[0.05,1.0]'
