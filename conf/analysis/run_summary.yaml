# @package _global_
# python -m deltaloco.analysis.run_summary run=<run dir> out=results/runs/<name>: publish one run
# (summary.json, metrics.csv, config.yaml, learning_curve.png).
run: ???         # the run directory
out: ???         # the folder to write, e.g. results/runs/<name>
command: null    # the command that produced the run, for summary.json (quote it: "command='python -m ...'")
force: false     # replace an existing summary in out
