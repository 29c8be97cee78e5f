#!/usr/bin/env bash
# Here, after a `run` of tools/gpu/session.sh: copy what it left under $OUT/run into the run directory and
# publish it (summary, metrics, learning curve, and the latest checkpoint). The GPU machine's files are
# read-only copies.
#   bash tools/gpu/ingest.sh <files_at> <run dir> <results dir> "<command the GPU ran>"
#   bash tools/gpu/ingest.sh <files_at>/<run>.tar ...   (session.sh together: the same folder, packed)
# GPU time comes in short sessions and runs/ does not outlive this machine, so the latest checkpoint (~6 MB
# for DELTA) is published too, as <results dir>/checkpoints/model_<it>.pt (only the latest is kept in the
# tree; git keeps the earlier ones): a later session rebuilds the run directory from it with
# tools/gpu/restore.sh and resumes the same run instead of starting over.
# File names and layout: deltaloco.rundir.RunDir, through tools/gpu/runs.py.
set -euo pipefail
src=$1 run=$2 dest=$3 cmd=$4
if [[ -f $src && $src == *.tar ]]; then
  unpacked=$(mktemp -d) && tar -xf "$src" -C "$unpacked" && src=$unpacked
fi
[[ -d $src/run ]] || { echo "no run/ under $src" >&2; exit 2; }
python tools/gpu/runs.py ingest "$src/run" "$run"
q="'"
# a Hydra quoted string: the command's own single quotes escaped
python -m deltaloco.analysis.run_summary "run=$run" "out=$dest" force=true "command='${cmd//$q/\\$q}'"
python tools/gpu/runs.py publish-checkpoint "$run" "$dest"
