# Root config: the defaults list, two top-level values and Hydra's output settings. Each group is one
# concern; pick options on the command line, e.g. `python -m deltaloco.train encoder=delta map=high`.
defaults:
  - encoder: delta
  - map: std
  - terrain: training
  - curriculum: standard
  - logger: none
  - env: default
  - reward: default
  - robot: raibo_like
  - train: default   # after env: a train preset may set env.num_envs (train=paper_envs)
  - override hydra/job_logging: stdout   # Python logging to the console only: no <job>.log file
  - _self_

seed: 0
# "auto" picks cuda when available, else cpu
device: auto

# No outputs/<date>/<time>/ per command: everything a run keeps is in its run directory
# (<train.runs_dir>/<name>/, with Hydra's record of the command in .hydra/). Sweeps keep Hydra's sweep
# folder (multirun.yaml, a launcher's logs) under <train.runs_dir>/.multirun/ (sweeps/common/multirun.yaml).
hydra:
  run:
    dir: .
  output_subdir: null
