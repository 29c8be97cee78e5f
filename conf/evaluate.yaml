# python -m deltaloco.evaluate run=<run dir | checkpoint> [key=value ...] (docs/evaluation.md): the
# paper's evaluations of one checkpoint. evaluate.* is the protocol (conf/evaluate/default.yaml: seeds,
# episodes, layouts, suite settings); the keys below belong to one command and, where null, take the
# protocol's value. set.<key>=<value> overrides the run's stored config for the evaluation.
defaults:
  - evaluate: default
  - _self_

run: ???          # run directory (its latest checkpoint) or <run>/checkpoints/model_<it>.pt
iteration: null   # checkpoint iteration of a run directory (null: the latest)
suites: null      # suites to run, e.g. [training] (null: evaluate.run, all four)
episodes: null    # per item and eval seed (null: evaluate.episodes, paper 200; quick: evaluate.quick)
seeds: null       # evaluation seeds, e.g. [0,1] (null: evaluate.seeds, paper [0,1,2,3,4]; quick: [0])
max_envs: null    # parallel envs per batch (null: evaluate.max_envs)
device: null      # cpu | cuda[:k] | auto (null: evaluate.device)
out: null         # output folder (null: <run>/evals; quick: <run>/evals/quick)
quick: false      # a quick check (evaluate.quick: 1 seed x 8 episodes, 1 layout) into <run>/evals/quick
resume: true      # continue an unfinished evaluation with the same settings in the output folder
set: {}           # overrides of the run's config, e.g. set.env.episode_length_s=1.0
