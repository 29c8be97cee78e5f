#!/usr/bin/env bash
# Here, after a `run` of `tools/gpu/session.sh timing`: publish the timing runs it left under $OUT/timing/
# (config.yaml, metrics.csv, status.json per run) into one folder per machine, with the command beside them.
#   bash tools/gpu/ingest_timing.sh <files_at> <dest, e.g. results/timing/h100-2026-12-20> "<command the GPU ran>"
# A run folder that already exists under <dest> is refused, never overwritten. Then:
#   python -m deltaloco.tables runs=results/runs timing_runs=results/timing out=results/tables ...
# File names and layout: deltaloco.rundir.RunDir, through tools/gpu/runs.py.
set -euo pipefail
src=$1 dest=$2 cmd=$3
[[ -d $src/timing ]] || { echo "no timing/ under $src" >&2; exit 2; }
mkdir -p "$dest"
shopt -s nullglob
for d in "$src"/timing/*/; do
  name=$(basename "$d")
  [[ -e $dest/$name ]] && { echo "ingest_timing: $dest/$name exists; refusing to overwrite it" >&2; exit 2; }
done
for d in "$src"/timing/*/; do
  name=$(basename "$d")
  python tools/gpu/runs.py copy-records "$d" "$dest/$name" > /dev/null
  echo "- \`$name\`: $(python tools/gpu/runs.py describe "$dest/$name"); command: \`$cmd\`" >> "$dest/README.md"
done
# an arm that failed before its first iteration has only its log (session.sh timing): its last error line
# goes into the README, the log beside it as <name>.failed.log
for log in "$src"/timing/*.log; do
  name=$(basename "$log" .log)
  [[ -d $src/timing/$name ]] && continue
  [[ -e $dest/$name.failed.log ]] && { echo "ingest_timing: $dest/$name.failed.log exists; refusing" >&2; exit 2; }
  cp "$log" "$dest/$name.failed.log"
  why=$(grep -E "Error" "$log" | tail -1 | cut -c1-300 || true)
  [[ -n $why ]] || why=$(grep -E "failed" "$log" | tail -1 | cut -c1-300 || true)
  echo "- \`$name\`: no run (failed before its first iteration): ${why:-see $name.failed.log}; command: \`$cmd\`" \
    >> "$dest/README.md"
done
echo "ingest_timing: $(ls -d "$dest"/*/ | wc -l) runs in $dest"
