#!/usr/bin/env bash
# Here, after a `run` of `tools/gpu/session.sh timing`: publish the timing runs it left under $OUT/timing/
# (config.yaml, metrics.csv, status.json per run) into one folder per machine, with the command beside them.
#   bash tools/gpu/ingest_timing.sh <files_at> <dest, e.g. results/timing/h100-2026-12-20> "<command the GPU ran>"
# A run folder that already exists under <dest> is refused, never overwritten. Then:
#   python -m deltaloco.tables --runs results/runs --timing-runs results/timing --out results/tables ...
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
  mkdir -p "$dest/$name"
  for f in config.yaml metrics.csv status.json; do install -m 644 "$d/$f" "$dest/$name/$f"; done
  python - "$dest/$name" "$cmd" >> "$dest/README.md" <<'PY'
import json, sys
from pathlib import Path

run, cmd = Path(sys.argv[1]), sys.argv[2]
st = json.loads((run / "status.json").read_text())
seg = st["segments"][-1]
print(
    f"- `{run.name}`: {st['iteration'] + 1} iterations, {st.get('state')}, on {seg['device_name']} "
    f"(machine {str(seg.get('machine'))[:8]}), commit {seg['commit']}, started {seg['started']}; "
    f"command: `{cmd}`"
)
PY
done
echo "ingest_timing: $(ls -d "$dest"/*/ | wc -l) runs in $dest"
