# @package _global_
# python -m deltaloco.analysis.compare runs=[<run>,...] out=<png> [key=value ...]: the learning curves of
# several runs (an experiment's arms) in one PNG, a windowed table (.md, .csv) beside it (docs/tables.md).
runs: ???        # run directories (or results dirs with metrics.csv)
labels: null     # one per run (null: the directory names)
out: ???         # the PNG to write (a .md and a .csv go beside it)
x: iteration     # x axis: iteration | env_steps
smooth: 10       # running mean over this many iterations
window: 50       # the table's window [iterations]
at: null         # START:END (e.g. at=100:200): compare the runs and arms over these iterations
arms: null       # with at: one arm name per run (null: its label)
