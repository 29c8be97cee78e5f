#!/usr/bin/env bash
# Here, before a GPU session that continues a published run: rebuild its run directory from what
# tools/gpu/ingest.sh committed under results/runs/<name> (config, metrics, status, latest checkpoint),
# so that `run` can carry it and `session.sh resume` continues the same run.
#   bash tools/gpu/restore.sh results/runs/<name> runs/gpu/<name>
# then carry [".gpu-c", "runs/gpu/<name>"] on the call that adds .gpu-c and resumes (room.sh check: 64 MiB).
# Refuses to touch an existing run directory: that one may hold newer work than the published copy.
# File names and layout: deltaloco.rundir.RunDir, through tools/gpu/runs.py.
set -euo pipefail
python tools/gpu/runs.py restore "$1" "$2"
