# @package _global_
# Map-resolution study: DELTA and AME at 26x16, 41x25, 81x49 and 161x97 cells over the same
# 2.0 m x 1.2 m (0.08, 0.05, 0.025, 0.0125 m spacing), standard curriculum, seeds 0-4 -> 40 runs in
# runs/resolution/<encoder>-<rows>x<cols>-standard-s<seed>/. Rows and columns come in pairs, so the swept
# option is a preset of sweeps/maps/ merged over the map group's option (map.tag follows rows x cols).
#   python -m deltaloco.train -m +sweep=resolution
defaults:
  - common/multirun
  - maps@map: 26x16
  - _self_

train:
  runs_dir: runs/resolution

hydra:
  sweeper:
    params:
      encoder: delta,ame
      map: std
      sweep/maps@map: 26x16,41x25,81x49,161x97
      curriculum: standard
      seed: range(0,5)
