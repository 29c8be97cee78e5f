"""What the training terrain costs to build: tiles, points, CPU time and memory (docs/terrain.md "Tiles per
type and stage").

    python tools/terrain_cost.py --columns 3                # the default grid with 3 tiles per (type, stage)
    python tools/terrain_cost.py --columns 1 --set terrain.grid.stages=[1,10] terrain.resolution=0.035

Builds the training grid (numpy) and the newton model of its heightfield blocks alone (no robots, on the
CPU), and prints one JSON line: tiles, points, blocks, the CPU time of the process for each part (the
machine's load does not enter) and the resident memory they add [MB]. One grid per process, so the
memory is not a leftover of an earlier one.
"""

from __future__ import annotations

import argparse
import json
import resource
import time


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--columns", type=int, required=True, help="tiles per (type, stage) for every type")
    p.add_argument("--set", dest="overrides", nargs="*", default=[], metavar="KEY=VALUE")
    a = p.parse_args(argv)

    from deltaloco.config import compose
    from deltaloco.sim.scene import terrain_builder
    from deltaloco.terrain import build_training_grid

    base = compose(list(a.overrides))
    types = [t for t, c in base.terrain.grid.columns.items() if int(c) > 0]
    cfg = compose([*a.overrides, *(f"terrain.grid.columns.{t}={a.columns}" for t in types)])
    rss0, cpu0 = _rss_mb(), time.process_time()
    grid = build_training_grid(cfg.terrain, seed=0)
    cpu1 = time.process_time()
    solver = cfg.env.solver
    builder, blocks = terrain_builder(
        grid.heights, grid.resolution, grid.origin, 0.01, 1.0, solver.terrain_block
    )
    builder.finalize(device="cpu")
    cpu2 = time.process_time()
    out = {
        "columns": a.columns,
        "overrides": list(a.overrides),
        "tiles": len(grid.tiles),
        "points": int(grid.heights.size),
        "blocks": blocks,
        "grid_cpu_s": round(cpu1 - cpu0, 2),
        "finalize_cpu_s": round(cpu2 - cpu1, 2),
        "rss_added_MB": round(_rss_mb() - rss0),
        "peak_rss_MB": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
