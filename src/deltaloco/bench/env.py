"""``python -m deltaloco.bench env``: policy steps per second of the full training env (random actions).

Each env step is one 100 Hz policy step (4 physics substeps, rewards, terminations, resets, both
observation groups). Writes ``env.json`` (a list of {"num_envs", "map", "env_steps_per_s", "device",
"commit"}) and ``env.md`` (card, commit, date) into ``--out``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from deltaloco.provenance import device_name, git_commit


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m deltaloco.bench env", description=__doc__)
    ap.add_argument("--device", default="auto", help="cuda, cpu or auto")
    ap.add_argument("--num-envs", type=int, nargs="+", default=[1024, 4096, 8192])
    ap.add_argument("--map", nargs="+", default=["26x16"], help="HxW map sizes, e.g. 26x16 41x25")
    ap.add_argument("--steps", type=int, default=200, help="timed policy steps per setting")
    ap.add_argument("--warmup", type=int, default=10, help="untimed steps first (compiles, graph capture)")
    ap.add_argument("--cuda-graph", action="store_true", help="replay the physics substep as a CUDA graph")
    ap.add_argument("--out", default="results/bench")
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. terrain.resolution=0.05")
    args = ap.parse_args(list(argv) if argv is not None else None)

    from deltaloco.config import compose, resolve_device
    from deltaloco.envs import make_env

    device = resolve_device(args.device)
    maps = []
    for m in args.map:
        try:
            h, w = (int(v) for v in m.lower().split("x"))
        except ValueError:
            raise SystemExit(f"--map takes HxW sizes like 26x16 or 41x25, got {m!r}") from None
        maps.append((h, w))
    rows, commit = [], git_commit()
    for h, w in maps:
        for n in args.num_envs:
            cfg = compose(
                [
                    f"map.rows={h}",
                    f"map.cols={w}",
                    f"env.cuda_graph={str(args.cuda_graph).lower()}",
                    *args.overrides,
                ]
            )
            env = make_env(cfg, device, num_envs=n)
            with torch.inference_mode():
                for _ in range(args.warmup):
                    env.step(2.0 * torch.rand(n, 12, device=device) - 1.0)
                actions = 2.0 * torch.rand(args.steps, n, 12, device=device) - 1.0
                _sync(device)
                t0 = time.perf_counter()
                for k in range(args.steps):
                    env.step(actions[k])
                _sync(device)
                dt = time.perf_counter() - t0
            rate = args.steps * n / dt
            rows.append(
                {
                    "num_envs": n,
                    "map": f"{h}x{w}",
                    "env_steps_per_s": rate,
                    "device": device,
                    "commit": commit,
                }
            )
            print(
                f"[bench env] {h}x{w} num_envs={n}: {rate:,.0f} env-steps/s ({dt / args.steps * 1e3:.2f} ms/step)"
            )
            del env
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "env.json").write_text(json.dumps(rows, indent=2) + "\n")
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Environment throughput",
        "",
        f"Card: {device_name(device)} ({device}); commit {commit}; {date}.",
        f"Random actions in [-1, 1], resets included, {args.steps} timed policy steps (4 substeps each) "
        f"after {args.warmup} warm-up steps; cuda_graph={args.cuda_graph}.",
        "",
        "| map | num_envs | env-steps/s |",
        "|---|---:|---:|",
        *[f"| {r['map']} | {r['num_envs']} | {r['env_steps_per_s']:,.0f} |" for r in rows],
        "",
    ]
    (out / "env.md").write_text("\n".join(lines))
