"""``python -m deltaloco.bench solver-load``: how many contacts and constraint rows the training scene uses.

The numbers that size ``env.solver.nconmax`` / ``njmax``: the training env (full terrain, curriculum,
resets) under random actions ``a ~ N(0, scale^2)`` per policy step (``scale`` 3 = ``init_std: 3.0``, the
widest exploration of a run's start; robots fall, lie on the ground and are reset), read after every
physics substep:

- ``contacts / env``: MuJoCo Warp's contacts of all worlds over ``N`` (they share one pool of ``nconmax * N``),
- ``broadphase pairs / env``: its candidate geom pairs (the same pool bounds them),
- ``contacts in one env``: the most contacts of a single world,
- ``constraint rows in one env``: ``nefc``, bounded per world by ``njmax`` (rows past it are dropped),
- ``solver iterations``: per world, against ``iterations``.

Writes ``solver_load.json`` and ``solver_load.md`` (distribution over substeps: mean, p99, p99.9, max) into
``--out`` (default ``runs/bench``).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from deltaloco.bench import provenance
from deltaloco.obs_layout import MapSpec

QUANTITIES = (
    ("contacts_per_env", "contacts / env (pool)"),
    ("pairs_per_env", "broadphase pairs / env (pool)"),
    ("contacts_max_env", "contacts in one env"),
    ("rows_max_env", "constraint rows in one env"),
    ("solver_iterations_max_env", "solver iterations of one env"),
)


def measure(env, *, steps: int, scale: float) -> dict[str, np.ndarray]:  # noqa: ANN001
    """Per-substep load of ``env`` over ``steps`` random-action policy steps (see the module docstring)."""
    sim, n = env.sim, env.num_envs
    d = sim.solver.mjw_data
    rows: dict[str, list[float]] = {k: [] for k, _ in QUANTITIES}
    substep = sim.substep

    def observed(q_des: torch.Tensor) -> None:
        substep(q_des)
        nacon = int(d.nacon.numpy()[0])
        world = d.contact.worldid.numpy()[: min(nacon, d.naconmax)]
        rows["contacts_per_env"].append(nacon / n)
        rows["pairs_per_env"].append(int(d.ncollision.numpy()[0]) / n)
        rows["contacts_max_env"].append(float(np.bincount(world, minlength=n).max()) if nacon else 0.0)
        rows["rows_max_env"].append(float(d.nefc.numpy().max()))
        rows["solver_iterations_max_env"].append(float(d.solver_niter.numpy().max()))

    sim.substep = observed
    try:
        with torch.inference_mode():
            for _ in range(steps):
                env.step(scale * torch.randn(n, 12, device=env.device))
    finally:
        del sim.substep
    return {k: np.asarray(v) for k, v in rows.items()}


def summarise(values: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    return {
        k: {
            "mean": float(v.mean()),
            "p99": float(np.percentile(v, 99)),
            "p99.9": float(np.percentile(v, 99.9)),
            "max": float(v.max()),
        }
        for k, v in values.items()
    }


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m deltaloco.bench solver-load", description=__doc__)
    ap.add_argument("--device", default="auto", help="cuda, cpu or auto")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--map", default="41x25", help="HxW map size")
    ap.add_argument("--steps", type=int, default=300, help="policy steps (4 substeps each)")
    ap.add_argument("--scale", type=float, default=3.0, help="std of the random actions (action units)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/bench")
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. env.solver.njmax=1024")
    args = ap.parse_args(list(argv) if argv is not None else None)

    from deltaloco.config import compose, resolve_device
    from deltaloco.envs import make_env

    device = resolve_device(args.device)
    spec = MapSpec.parse(args.map.lower())
    cfg = compose([f"map.rows={spec.rows}", f"map.cols={spec.cols}", *args.overrides])
    torch.manual_seed(args.seed)
    env = make_env(cfg, device, num_envs=args.num_envs)
    d = env.sim.solver.mjw_data
    t0 = time.perf_counter()
    stats = summarise(measure(env, steps=args.steps, scale=args.scale))
    record = {
        **provenance("solver-load", argv, device),
        "num_envs": args.num_envs,
        "map": args.map,
        "steps": args.steps,
        "scale": args.scale,
        "overrides": args.overrides,
        "nconmax": int(d.naconmax) // args.num_envs,
        "njmax": int(d.njmax),
        "iterations": int(env.sim.solver.mjw_model.opt.iterations),
        "seconds": time.perf_counter() - t0,
        "stats": stats,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "solver_load.json").write_text(json.dumps(record, indent=2) + "\n")
    lines = [
        "# Solver load of the training scene",
        "",
        f"`{record['command']}`; {record['card']} ({device}); commit {record['commit']}; {record['date']}.",
        f"{args.num_envs} envs x {args.steps} policy steps x 4 substeps, random actions N(0, {args.scale}^2), "
        f"map {args.map}; capacities in use: nconmax {record['nconmax']} / env (pool), njmax {record['njmax']}, "
        f"iterations {record['iterations']}.",
        "",
        "| per substep | mean | p99 | p99.9 | max |",
        "|---|---:|---:|---:|---:|",
        *[
            f"| {label} | {stats[k]['mean']:.2f} | {stats[k]['p99']:.1f} | {stats[k]['p99.9']:.1f} | {stats[k]['max']:.0f} |"
            for k, label in QUANTITIES
        ],
        "",
    ]
    (out / "solver_load.md").write_text("\n".join(lines))
    print("\n".join(lines))
