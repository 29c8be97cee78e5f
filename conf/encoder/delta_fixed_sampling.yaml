# Ablation "Fixed Sampling": no query-conditioned and no scout offsets; every layer samples at b(r_0).
defaults:
  - delta
  - _self_

deformable: false
scout_refinement: false
