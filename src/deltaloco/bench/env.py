"""``python -m deltaloco.bench env``: policy steps per second of the full training env (random actions).

Each env step is one 100 Hz policy step (4 physics substeps, rewards, terminations, resets, both
observation groups). Writes ``env.json`` (a list of {"num_envs", "map", "env_steps_per_s", "device",
"commit"}) and ``env.md`` (card, commit, date) into ``--out``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from deltaloco.provenance import device_name, git_commit


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _fmt(rate: float | None) -> str:
    return "—" if rate is None else f"{rate:,.0f}"


def _time_env(env, args: argparse.Namespace, device: str, *, physics: bool) -> dict[str, float]:  # noqa: ANN001
    """Timed random-action policy steps (resets included); optionally the physics alone."""
    n = env.num_envs
    out: dict[str, float] = {}
    with torch.inference_mode():
        for _ in range(args.warmup):
            env.step(2.0 * torch.rand(n, 12, device=device) - 1.0)
        actions = 2.0 * torch.rand(args.steps, n, 12, device=device) - 1.0
        _sync(device)
        t0 = time.perf_counter()
        for k in range(args.steps):
            env.step(actions[k])
        _sync(device)
        out["env_steps_per_s"] = args.steps * n / (time.perf_counter() - t0)
        out["ms_per_step"] = (time.perf_counter() - t0) / args.steps * 1e3
        if physics:
            t0 = time.perf_counter()
            for _ in range(args.steps):
                for _ in range(env.substeps):
                    env.sim.substep(env.q_des)
            _sync(device)
            out["physics_steps_per_s"] = args.steps * n / (time.perf_counter() - t0)
    return out


def _write(rows: list[dict], args: argparse.Namespace, device: str, commit: str) -> None:
    """Write env.json / env.md (after every setting, so a run cut short keeps what it measured)."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "env.json").write_text(json.dumps(rows, indent=2) + "\n")
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Environment throughput",
        "",
        f"Card: {device_name(device)} ({device}); commit {commit}; {date}.",
        f"Random actions in [-1, 1], resets included, {args.steps} timed policy steps (4 substeps each) "
        f"after {args.warmup} warm-up steps. `physics only`: the same number of 4-substep physics steps "
        "without observations, rewards, curriculum or resets (eager; where the rest of the time goes).",
        "",
        "| map | num_envs | cuda_graph | overrides | env-steps/s | physics only (env-steps/s) |",
        "|---|---:|---|---|---:|---:|",
        *[
            f"| {r['map']} | {r['num_envs']} | {r['cuda_graph']} | {' '.join(r.get('overrides', [])) or '—'} | "
            f"{_fmt(r['env_steps_per_s'])} | {_fmt(r.get('physics_steps_per_s'))} |"
            + (f" {r['error']} |" if r.get("error") else "")
            for r in rows
        ],
        "",
    ]
    (out / "env.md").write_text("\n".join(lines))


def _time_in_subprocess(args: argparse.Namespace, device: str, h: int, w: int, n: int, mode: str) -> dict:
    """One setting timed by ``python -m deltaloco.bench env --isolate no`` in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable, "-m", "deltaloco.bench", "env", "--device", device, "--num-envs", str(n),
            "--map", f"{h}x{w}", "--cuda-graph", mode, "--steps", str(args.steps),
            "--warmup", str(args.warmup), "--isolate", "no", "--out", tmp, *args.overrides,
        ]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True)
        try:
            (row,) = json.loads((Path(tmp) / "env.json").read_text())
        except (OSError, ValueError):
            tail = [ln for ln in (proc.stderr + proc.stdout).splitlines() if ln.strip()][-3:]
            return {"env_steps_per_s": None, "error": f"exit {proc.returncode}: {' | '.join(tail)}"[:300]}
    return {
        k: v
        for k, v in row.items()
        if k not in ("num_envs", "map", "cuda_graph", "device", "card", "commit", "overrides")
    }


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m deltaloco.bench env", description=__doc__)
    ap.add_argument("--device", default="auto", help="cuda, cpu or auto")
    ap.add_argument("--num-envs", type=int, nargs="+", default=[1024, 4096, 8192])
    ap.add_argument("--map", nargs="+", default=["26x16"], help="HxW map sizes, e.g. 26x16 41x25")
    ap.add_argument("--steps", type=int, default=200, help="timed policy steps per setting")
    ap.add_argument("--warmup", type=int, default=10, help="untimed steps first (compiles, graph capture)")
    ap.add_argument(
        "--cuda-graph",
        nargs="+",
        default=["physics"],
        choices=["off", "physics", "step"],
        help="env.cuda_graph modes to time (default: the training default, physics; step: cuda only; "
        "off also times the physics alone)",
    )
    ap.add_argument(
        "--isolate",
        choices=["auto", "yes", "no"],
        default="auto",
        help="time each setting in a fresh process (auto: on cuda, where a failed graph capture leaves "
        "the process's CUDA state broken for every later setting)",
    )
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
    isolate = args.isolate == "yes" or (args.isolate == "auto" and device.startswith("cuda"))
    for h, w in maps:
        for n in args.num_envs:
            for mode in args.cuda_graph:
                cfg = compose([f"map.rows={h}", f"map.cols={w}", f"env.cuda_graph={mode}", *args.overrides])
                row = {
                    "num_envs": n,
                    "map": f"{h}x{w}",
                    "cuda_graph": mode,
                    "device": device,
                    "card": device_name(device),
                    "commit": commit,
                    "overrides": list(args.overrides),
                }
                if isolate:
                    row.update(_time_in_subprocess(args, device, h, w, n, mode))
                else:
                    # one failing setting (e.g. out of memory) must not lose the others
                    try:
                        env = make_env(cfg, device, num_envs=n)
                        row.update(_time_env(env, args, device, physics=mode == "off"))
                    except Exception as err:
                        row.update(env_steps_per_s=None, error=f"{type(err).__name__}: {err}"[:300])
                rows.append(row)
                rate = row["env_steps_per_s"]
                print(
                    f"[bench env] {h}x{w} num_envs={n} cuda_graph={mode}: "
                    + (f"{rate:,.0f} env-steps/s" if rate else row["error"]),
                    flush=True,
                )
                _write(rows, args, device, commit)
    _write(rows, args, device, commit)
