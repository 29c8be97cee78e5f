# Fine-grained curriculum: the standard rules on the terrain set whose stepping stones have half the
# standard stone radius (selects terrain=fine; an explicit terrain=... on the command line still wins).
# Needs `terrain` before `curriculum` in conf/config.yaml's defaults list.
defaults:
  - standard
  - override /terrain@_global_.terrain: fine
  - _self_

name: fine
