# Root config: defaults only. Each group is one concern; pick options on the command line,
# e.g. `python -m deltaloco.train encoder=delta map=high`.
defaults:
  - encoder: delta
  - map: std
  - terrain: training
  - curriculum: standard
  - train: default
  - logger: none
  - env: default
  - reward: default
  - robot: raibo_like
  - _self_

seed: 0
# "auto" picks cuda when available, else cpu
device: auto
