#!/usr/bin/env bash
# Here, before a GPU session that continues a published run: rebuild its run directory from what
# tools/gpu/ingest.sh committed under results/runs/<name> (config, metrics, status, latest checkpoint),
# so that `run` can carry it and `session.sh resume` continues the same run.
#   bash tools/gpu/restore.sh results/runs/<name> runs/gpu/<name>
# then carry [".gpu-c", "runs/gpu/<name>"] on the call that adds .gpu-c and resumes (room.sh check: 64 MiB).
# Refuses to touch an existing run directory: that one may hold newer work than the published copy.
set -euo pipefail
src=$1 run=$2
for f in config.yaml metrics.csv status.json; do
  [[ -f $src/$f ]] || { echo "restore: $src/$f missing: not a published run" >&2; exit 2; }
done
ls "$src"/checkpoints/model_*.pt > /dev/null 2>&1 || { echo "restore: no checkpoint in $src/checkpoints" >&2; exit 2; }
[[ -e $run ]] && { echo "restore: $run exists; resume it as it is, or move it away first" >&2; exit 2; }
mkdir -p "$run/checkpoints"
install -m 644 "$src/config.yaml" "$src/metrics.csv" "$src/status.json" "$run/"
install -m 644 "$src"/checkpoints/model_*.pt "$run/checkpoints/"
echo "restore: $run rebuilt from $src ($(ls "$run/checkpoints"))"
