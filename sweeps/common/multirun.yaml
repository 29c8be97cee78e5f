# @package _global_
# Shared by every paper sweep (included from their defaults lists): a multirun whose runs go to
# train.runs_dir (set per sweep to runs/<sweep name>) and that is safe to re-run (docs/sweeps.md).
train:
  # finished runs are skipped, cut-off ones resumed from their latest checkpoint, nothing overwritten
  if_exists: skip_or_resume
hydra:
  mode: MULTIRUN              # `python -m deltaloco.train +sweep=<name>` sweeps even without -m
  sweep:
    # Hydra's per-job output (.hydra/, logs) beside the runs; hidden, so deltaloco.tables ignores it
    dir: ${train.runs_dir}/.multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
