# Ablation "w/o Scout": no scout patch / MLP_r; tokens sampled at s = b(r~).
defaults:
  - delta
  - _self_

scout_refinement: false
