# python -m deltaloco.evaluate figures [run=<run dir | checkpoint>] [key=value ...] (docs/evaluation.md):
# the attention figure (needs a DELTA run) and the terrain gallery, as PNG. evaluate.figures.* sets what
# they show (conf/evaluate/default.yaml); set.<key>=<value> overrides the run's stored config.
defaults:
  - evaluate: default
  - _self_

run: null                      # run directory or checkpoint (the gallery alone needs none)
iteration: null                # checkpoint iteration of a run directory (null: the latest)
only: [attention, gallery]     # which figures
out: null                      # output folder (null: evaluate.figures.out, results/figures)
device: null                   # cpu | cuda[:k] | auto (null: evaluate.device)
set: {}                        # overrides of the run's config
