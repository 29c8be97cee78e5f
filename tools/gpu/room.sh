#!/usr/bin/env bash
# The device tool carries at most 64 MiB a call: this working tree's tracked and untracked-not-ignored
# files plus the carried half of the GPU stack (.gpu-a or .gpu-b, ~45 MiB each). Nothing on the GPU machine
# reads results/ (~11 MB of tables, runs and PNGs), so move it aside for the GPU calls and back after.
#   bash tools/gpu/room.sh check   # what a call carrying .gpu-a / .gpu-b would take, against the limit
#   bash tools/gpu/room.sh out     # results/ -> $ROOM_ASIDE (default /tmp/deltaloco-results-aside)
#   bash tools/gpu/room.sh back    # and back (before ingest.sh, which writes into results/)
# Neither move overwrites: each refuses if its destination exists. results/ is committed, so if the aside
# copy is ever lost, `git checkout -- results` brings back the last commit of it.
set -euo pipefail
aside=${ROOM_ASIDE:-/tmp/deltaloco-results-aside}
limit=$((64 * 1024 * 1024))
# (a tracked file missing from the tree, as results/ while aside, is not carried: stat skips it)
tree_bytes() {
  { git ls-files -co --exclude-standard -z | xargs -0 -r stat -c %s 2>/dev/null || true; } \
    | awk '{s += $1} END {print s + 0}'
}
case ${1:-} in
  check)
    tree=$(tree_bytes)
    for half in .gpu-a .gpu-b .gpu-c; do
      [[ -d $half ]] || { echo "$half: missing (bash ../shared/gpu/stage.sh; .gpu-c: tools/gpu/stage_clang.sh)"; continue; }
      total=$((tree + $(du -sb "$half" | cut -f1)))
      verdict=$([[ $total -le $limit ]] && echo fits || echo "TOO LARGE: bash tools/gpu/room.sh out")
      printf '%s: tree %.1f MiB + %s = %.1f MiB of 64: %s\n' "$half" "$(bc -l <<< "$tree / 1048576")" \
        "$half" "$(bc -l <<< "$total / 1048576")" "$verdict"
    done
    [[ -d $aside ]] && echo "results/ is aside in $aside (bash tools/gpu/room.sh back)"
    exit 0
    ;;
  out)
    [[ -d results ]] || { echo "room: no results/ here" >&2; exit 2; }
    [[ -e $aside ]] && { echo "room: $aside exists; move it back or away first" >&2; exit 2; }
    mv results "$aside" && echo "room: results/ moved to $aside; bash tools/gpu/room.sh back when done"
    ;;
  back)
    [[ -d $aside ]] || { echo "room: nothing aside in $aside" >&2; exit 2; }
    [[ -e results ]] && { echo "room: results/ exists here; compare it with $aside by hand" >&2; exit 2; }
    mv "$aside" results && echo "room: results/ is back"
    ;;
  *)
    echo "usage: bash tools/gpu/room.sh check|out|back" >&2
    exit 2
    ;;
esac
