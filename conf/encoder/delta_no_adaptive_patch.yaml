# Ablation "w/o Adapt. Patch": final layer encodes the plain 9x9 centre-relative patch with one MLP.
defaults:
  - delta
  - _self_

adaptive_patch: false
