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
for d in "$src"/timing/*/; do
  name=$(basename "$d")
  [[ -e $dest/$name ]] && { echo "ingest_timing: $dest/$name exists; refusing to overwrite it" >&2; exit 2; }
done
for d in "$src"/timing/*/; do
  name=$(basename "$d")
  python tools/gpu/runs.py copy-records "$d" "$dest/$name" > /dev/null
  echo "- \`$name\`: $(python tools/gpu/runs.py describe "$dest/$name"); command: \`$cmd\`" >> "$dest/README.md"
done
echo "ingest_timing: $(ls -d "$dest"/*/ | wc -l) runs in $dest"
