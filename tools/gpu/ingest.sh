#!/usr/bin/env bash
# Here, after a `run` of tools/gpu/session.sh: copy what it left under $OUT/run into the run directory and
# publish it (summary, metrics, learning curve). The GPU machine's files are read-only copies.
#   bash tools/gpu/ingest.sh <files_at> <run dir> <results dir> "<command the GPU ran>"
set -euo pipefail
src=$1 run=$2 dest=$3 cmd=$4
[[ -d $src/run ]] || { echo "no run/ under $src" >&2; exit 2; }
mkdir -p "$run/checkpoints"
for f in metrics.csv status.json config.yaml; do
  [[ -f $src/run/$f ]] && install -m 644 "$src/run/$f" "$run/$f"
done
for f in "$src"/run/model_*.pt; do
  [[ -f $f ]] && install -m 644 "$f" "$run/checkpoints/$(basename "$f")"
done
python -m deltaloco.analysis.run_summary "$run" --out "$dest" --force --command "$cmd"
