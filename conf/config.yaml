# Root config: defaults only. Each group is one concern; pick options on the command line,
# e.g. `python -m deltaloco.train encoder=delta map=high`.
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
  - _self_

seed: 0
# "auto" picks cuda when available, else cpu
device: auto
