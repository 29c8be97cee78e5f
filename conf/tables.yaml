# python -m deltaloco.tables [key=value ...] (docs/tables.md): every table of the paper, rebuilt from the
# run directories on disk. The published results/tables: runs=results/runs out=results/tables.
runs: runs                  # root of the run directories
out: null                   # output folder (null: <runs>-tables beside the runs; results/ only from published runs)
format: all                 # md | latex | csv | json (stdout) | all (md, latex and csv)
figures: false              # also write learning- and training-curve PNGs into <out>/figures
include_unfinished: false   # use runs not yet finished
timing_runs: null           # root of the runs the efficiency table times (null: runs)
