# Fine-grained curriculum: the standard training terrain with stepping_stones swapped for
# fine_stepping_stones (half the stone radius). Everything else, courses included, as in training.yaml.
defaults:
  - training
  - _self_

name: fine
grid:
  columns:
    stepping_stones: 0
    fine_stepping_stones: 3
