"""``python -m deltaloco.bench env``: policy steps per second of the full training env (random actions).

Each env step is one 100 Hz policy step (4 physics substeps, rewards, terminations, curriculum, resets,
both observation groups with their noise). Swept over ``--map`` x ``--num-envs`` x ``--cuda-graph`` modes
(``off``, ``physics``, ``step``); ``--physics-only`` adds, per map and env count, the ceiling: the same
number of 4-substep physics steps replayed as the simulator's graph, nothing else. ``off`` rows also time
the physics alone, eager (``physics_steps_per_s``).

The actions are random, uniform in [-1, 1] (``--action-std S``: normal with std ``S``, as the training's
exploration starts, ``init_std`` 3.0), unless ``--policy RUN_OR_CHECKPOINT`` names a trained actor: then
each step's actions are that actor's samples (its own exploration noise, as in training) on the env's
observations, and only ``env.step`` is timed (CUDA events around it on cuda; the actor's own time is left
out); the map is the policy's. ``--settle N`` (default 200 with a policy, else 0) steps the same kind of
actions untimed first, so the timed steps start from the states such actions lead to rather than from the
spawn pose.

On cuda (``--isolate auto``) every (map, num_envs) runs in a fresh process that times its modes one after
the other on one env (``physics-only`` after ``physics``, ``step`` last: a capture that breaks the process's
CUDA state cannot spoil the others, whose rows are written as soon as they are measured); ``--isolate
setting`` gives every mode its own process, ``no`` runs everything here (the CPU default). An error is
recorded in its row.

Writes ``env.json`` (rows with card, commit, date and command), ``env.md`` (a table per card) and
``env.png`` into ``--out`` (default ``runs/bench``; ``results/bench`` only when named). Rows of an
existing ``env.json`` are kept: a new row replaces the one with the same (card, map, num_envs, mode,
overrides), so another card's rows, or other settings, are never lost. ``--merge ENV_JSON...`` measures
nothing and merges those files' rows into ``--out`` the same way (e.g. a GPU machine's output into
``results/bench``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import shlex
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from deltaloco.obs_layout import MapSpec
from deltaloco.provenance import device_name, git_commit

MODES = ("off", "physics", "step")
PHYSICS_ONLY = "physics-only"
ORDER = ("off", "physics", PHYSICS_ONLY, "step")
"""The order the settings of one (map, num_envs) are timed in: ``step`` last (a failed capture may leave
the process's CUDA state broken), ``physics-only`` after ``physics`` (it replays the graph captured there)."""


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _fmt(rate: float | None) -> str:
    return "—" if rate is None else f"{rate:,.0f}"


RANDOM = "random"
"""The ``actions`` of a row of uniform random actions (and of rows written before the label existed)."""


def _random_actions(args: argparse.Namespace, shape: tuple[int, ...], device: str) -> torch.Tensor:
    """Uniform in [-1, 1], or normal with std ``--action-std``."""
    if args.action_std is None:
        return 2.0 * torch.rand(shape, device=device) - 1.0
    return args.action_std * torch.randn(shape, device=device)


def row_key(r: dict) -> tuple:
    """Rows with the same key measure the same thing: a newer one replaces an older one."""
    return (
        r.get("card"),
        r["map"],
        int(r["num_envs"]),
        r["cuda_graph"],
        tuple(r.get("overrides", [])),
        r.get("actions", RANDOM),
    )


def merge_rows(old: list[dict], new: list[dict]) -> list[dict]:
    """``old`` with every row of the same :func:`row_key` as a ``new`` row replaced in place, then the rest of
    ``new``; rows of other cards or settings are kept."""
    fresh = {row_key(r): r for r in new}
    merged = [fresh.pop(row_key(r), r) for r in old]
    return merged + [r for r in new if row_key(r) in fresh]


def _policy_steps(env, actor, steps: int, device: str) -> float:  # noqa: ANN001
    """``steps`` env steps on ``actor``'s sampled actions; returns the seconds ``env.step`` took (CUDA
    events around each step on cuda, read once at the end: no host sync inside the loop)."""
    cuda = device.startswith("cuda")
    marks, total = [], 0.0
    obs = env.get_observations()
    for _ in range(steps):
        actions = actor(obs, stochastic_output=True)
        if cuda:
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            start.record()
            obs = env.step(actions)[0]
            end.record()
            marks.append((start, end))
        else:
            t0 = time.perf_counter()
            obs = env.step(actions)[0]
            total += time.perf_counter() - t0
    _sync(device)
    return total + sum(a.elapsed_time(b) for a, b in marks) / 1e3


def _time_env(env, mode: str, args: argparse.Namespace, device: str, actor=None) -> dict:  # noqa: ANN001
    """Time one setting on ``env`` (random actions in [-1, 1], or ``actor``'s; resets included); see
    :data:`ORDER`. ``args``: ``steps``, ``warmup``, ``settle`` and ``action_std`` as the CLI's."""
    n, sim = env.num_envs, env.sim
    out: dict = {}
    with torch.inference_mode():
        if mode == PHYSICS_ONLY:
            if sim.graph is None:
                sim.capture()
            for _ in range(args.warmup):
                sim.substep(env.q_des)
            _sync(device)
            t0 = time.perf_counter()
            for _ in range(args.steps):
                for _ in range(env.substeps):
                    sim.substep(env.q_des)
            _sync(device)
            dt = time.perf_counter() - t0
            return {"env_steps_per_s": args.steps * n / dt, "ms_per_step": dt / args.steps * 1e3}
        if mode == "step" and not device.startswith("cuda"):
            raise ValueError(f"cuda_graph='step' needs a cuda device, got {device}")
        env.cuda_graph_mode = mode
        if mode == "off":
            sim.graph = None
        if actor is not None:
            _policy_steps(env, actor, args.warmup + args.settle, device)
            dt = _policy_steps(env, actor, args.steps, device)
        else:
            for _ in range(args.warmup + args.settle):
                env.step(_random_actions(args, (n, 12), device))
            actions = _random_actions(args, (args.steps, n, 12), device)
            _sync(device)
            t0 = time.perf_counter()
            for k in range(args.steps):
                env.step(actions[k])
            _sync(device)
            dt = time.perf_counter() - t0
        out.update(env_steps_per_s=args.steps * n / dt, ms_per_step=dt / args.steps * 1e3)
        if env.cuda_graph_mode != mode:  # a failed step capture fell back (logged)
            out["fallback"] = f"ran as {env.cuda_graph_mode}: {env.graph_fallback}"[:300]
        if mode == "step" and env.step_graph_solver_loop is not None:
            out["solver_loop"] = env.step_graph_solver_loop
        if mode == "off":
            t0 = time.perf_counter()
            for _ in range(args.steps):
                for _ in range(env.substeps):
                    sim.substep(env.q_des)
            _sync(device)
            out["physics_steps_per_s"] = args.steps * n / (time.perf_counter() - t0)
    return out


def _settings(args: argparse.Namespace) -> list[str]:
    wanted = set(args.cuda_graph) | ({PHYSICS_ONLY} if args.physics_only else set())
    return [m for m in ORDER if m in wanted]


def _measure_here(args: argparse.Namespace, device: str, h: int, w: int, n: int, emit) -> None:  # noqa: ANN001
    """Build one env and time every setting of :func:`_settings` on it, calling ``emit(mode, fields)``."""
    from deltaloco.config import compose
    from deltaloco.envs import make_env
    from deltaloco.rundir import load_policy

    modes = _settings(args)
    try:
        t0 = time.perf_counter()
        first = "physics" if modes == [PHYSICS_ONLY] else modes[0]
        cfg = compose([f"map.rows={h}", f"map.cols={w}", f"env.cuda_graph={first}", *args.overrides])
        actor = None if args.policy is None else load_policy(args.policy, device=device).actor
        env = make_env(cfg, device, num_envs=n)
        build_s = time.perf_counter() - t0
    except Exception as err:  # noqa: BLE001 - one failing setting (e.g. out of memory) must not lose the others
        for mode in modes:
            emit(mode, {"env_steps_per_s": None, "error": f"{type(err).__name__}: {err}"[:300]})
        return
    for mode in modes:
        try:
            emit(mode, {**_time_env(env, mode, args, device, actor), "build_s": build_s})
        except Exception as err:  # noqa: BLE001
            emit(mode, {"env_steps_per_s": None, "error": f"{type(err).__name__}: {err}"[:300]})


def _measure_in_subprocess(args, device: str, h: int, w: int, n: int, modes: list[str], emit) -> None:  # noqa: ANN001
    """The settings ``modes`` of one (map, num_envs) timed by ``--isolate no`` in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        graphs = [m for m in modes if m != PHYSICS_ONLY]
        cmd = [
            sys.executable, "-m", "deltaloco.bench", "env", "--device", device, "--num-envs", str(n),
            "--map", f"{h}x{w}", "--steps", str(args.steps), "--warmup", str(args.warmup), "--isolate", "no",
            "--out", tmp, *(["--cuda-graph", *graphs] if graphs else ["--cuda-graph"]),
            *(["--physics-only"] if PHYSICS_ONLY in modes else []),
            "--settle", str(args.settle),
            *(["--policy", str(args.policy)] if args.policy else []),
            *(["--action-std", str(args.action_std)] if args.action_std is not None else []),
            *args.overrides,
        ]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True)
        try:
            rows = {r["cuda_graph"]: r for r in json.loads((Path(tmp) / "env.json").read_text())}
        except (OSError, ValueError):
            rows = {}
        tail = [ln for ln in (proc.stderr + proc.stdout).splitlines() if ln.strip()][-3:]
        for mode in modes:
            if mode in rows:
                keep = (
                    "num_envs",
                    "map",
                    "cuda_graph",
                    "device",
                    "card",
                    "commit",
                    "overrides",
                    "actions",
                    "date",
                    "command",
                )
                emit(mode, {k: v for k, v in rows[mode].items() if k not in keep})
            else:
                emit(
                    mode,
                    {"env_steps_per_s": None, "error": f"exit {proc.returncode}: {' | '.join(tail)}"[:300]},
                )


def write(rows: list[dict], out: Path) -> list[dict]:
    """Merge ``rows`` into ``out/env.json`` (:func:`merge_rows`) and rewrite env.md and env.png from all rows."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "env.json"
    old = json.loads(path.read_text()) if path.exists() else []
    merged = merge_rows(old, rows)
    path.write_text(json.dumps(merged, indent=2) + "\n")
    (out / "env.md").write_text(render_md(merged))
    from deltaloco.bench.plot import plot_env

    plot_env(merged, out)
    return merged


def render_md(rows: list[dict]) -> str:
    """env.md: one table per card (rows sorted by map, num_envs, mode) and the commands that made them."""
    lines = [
        "# Environment throughput",
        "",
        "Generated by `python -m deltaloco.bench env` from env.json (rows merged over runs; each row keeps its "
        "card, commit, date and command). Actions: `random` (uniform in [-1, 1]), `normal std S` (N(0, S^2); "
        "the training's exploration starts at std 3) or `policy <run>@<iteration>` (that actor's samples, only "
        "the env step timed), `after N steps` of them untimed (`--settle`; 200 with a policy); resets "
        "included; an env step is one policy step of 4 physics substeps. `physics-only`: the 4-substep "
        "physics alone, replayed as the simulator's graph (the ceiling of a whole-step graph); `physics eager`: the same physics stepped "
        "eagerly, timed in the `off` setting.",
    ]
    order = {m: i for i, m in enumerate(ORDER)}
    for card in sorted({str(r.get("card")) for r in rows}):
        mine = sorted(
            (r for r in rows if str(r.get("card")) == card),
            key=lambda r: (
                r["map"],
                int(r["num_envs"]),
                order.get(r["cuda_graph"], 9),
                r.get("actions", RANDOM),
                r.get("overrides", []),
            ),
        )
        lines += [
            "",
            f"## {card}",
            "",
            "| map | num_envs | mode | actions | overrides | env-steps/s | ms/step | physics eager (env-steps/s) "
            "| commit | date | note |",
            "|---|---:|---|---|---|---:|---:|---:|---|---|---|",
        ]
        for r in mine:
            note = (
                r.get("error")
                or r.get("fallback")
                or (f"solver loop {r['solver_loop']}" if r.get("solver_loop") else "")
            )
            ms = r.get("ms_per_step")
            lines.append(
                f"| {r['map']} | {r['num_envs']} | {r['cuda_graph']} | {r.get('actions', RANDOM)} | "
                f"{' '.join(r.get('overrides', [])) or '—'} | "
                f"{_fmt(r.get('env_steps_per_s'))} | {'—' if ms is None else f'{ms:.2f}'} | "
                f"{_fmt(r.get('physics_steps_per_s'))} | {r.get('commit', '?')} | {r.get('date', '—')} | "
                f"{str(note).replace('|', '/')} |"
            )
        commands = sorted({r["command"] for r in mine if r.get("command")})
        if commands:
            lines += ["", "Commands:", *[f"- `{c}`" for c in commands]]
    return "\n".join(lines) + "\n"


def _split_overrides(args: argparse.Namespace) -> None:
    """Hydra overrides (``key=value``) typed right after a list option belong to ``overrides``; the lists are
    checked here (argparse would hand them to the list option and fail)."""
    moved = []
    for name in ("num_envs", "map", "cuda_graph"):
        values = getattr(args, name)
        if values is None:  # --map not given
            continue
        moved += [v for v in values if "=" in v]
        setattr(args, name, [v for v in values if "=" not in v])
    args.overrides = moved + list(args.overrides)
    bad = [m for m in args.cuda_graph if m not in MODES]
    if bad:
        raise SystemExit(f"--cuda-graph {' '.join(bad)}: valid modes are {', '.join(MODES)}")
    try:
        args.num_envs = [int(v) for v in args.num_envs]
    except ValueError:
        raise SystemExit(f"--num-envs takes integers, got {' '.join(args.num_envs)}") from None


def _policy_source(target: str) -> tuple[str, str]:
    """``("policy <run>@<iteration>", "<rows>x<cols>")`` of a run directory or checkpoint, checked before any
    simulator is built (a target that does not load exits with its reason)."""
    from deltaloco.rundir import CheckpointError, load_policy

    try:
        policy = load_policy(target)
    except (FileNotFoundError, ValueError, CheckpointError) as err:
        raise SystemExit(f"--policy: {err}") from None
    spec = MapSpec.from_config(policy.cfg.map)
    return f"policy {policy.run_dir.name}@{policy.iteration}", f"{spec.rows}x{spec.cols}"


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m deltaloco.bench env", description=__doc__)
    ap.add_argument("--device", default="auto", help="cuda, cpu or auto")
    ap.add_argument("--num-envs", nargs="+", default=["1024", "4096", "8192"])
    ap.add_argument(
        "--map", nargs="+", default=None, help="HxW map sizes, e.g. 26x16 41x25 (default 26x16; the policy's)"
    )
    ap.add_argument("--steps", type=int, default=100, help="timed policy steps per setting")
    ap.add_argument("--warmup", type=int, default=10, help="untimed steps first (compiles, graph capture)")
    ap.add_argument(
        "--cuda-graph",
        nargs="*",
        default=["physics"],
        help=f"env.cuda_graph modes to time: {', '.join(MODES)}",
    )
    ap.add_argument("--physics-only", action="store_true", help="also time the physics alone, replayed")
    ap.add_argument(
        "--policy",
        default=None,
        metavar="RUN_OR_CHECKPOINT",
        help="actions from this run's latest checkpoint (or this model_<it>.pt) instead of random ones",
    )
    ap.add_argument(
        "--settle",
        type=int,
        default=None,
        help="untimed steps of the actions first (default 200 with --policy, else 0)",
    )
    ap.add_argument(
        "--action-std", type=float, default=None, help="random actions ~ N(0, std^2) instead of U(-1, 1)"
    )
    ap.add_argument(
        "--isolate",
        choices=["auto", "yes", "setting", "no"],
        default="auto",
        help="auto (on cuda) / yes: a fresh process per (map, num_envs); setting: per mode too; no: here",
    )
    ap.add_argument("--out", default="runs/bench", help="folder of env.json/md/png (rows merged into it)")
    ap.add_argument(
        "--merge",
        nargs="+",
        default=None,
        metavar="ENV_JSON",
        help="measure nothing: merge the rows of these env.json files into --out (e.g. a GPU run's output)",
    )
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. env.solver.njmax=1024")
    args = ap.parse_args(list(argv) if argv is not None else None)
    if args.merge:
        rows = []
        for path in args.merge:
            try:
                rows = merge_rows(rows, json.loads(Path(path).read_text()))
            except (OSError, ValueError) as err:
                raise SystemExit(f"--merge {path}: not a readable env.json ({err})") from None
        merged = write(rows, Path(args.out))
        print(f"[bench env] merged {len(rows)} rows into {args.out}/env.json ({len(merged)} rows)")
        return
    _split_overrides(args)
    if not _settings(args):
        raise SystemExit("nothing to time: give --cuda-graph modes and/or --physics-only")

    from deltaloco.config import resolve_device

    device = resolve_device(args.device)
    actions = RANDOM if args.action_std is None else f"normal std {args.action_std:g}"
    if args.policy is not None and args.action_std is not None:
        raise SystemExit("--policy and --action-std exclude each other: the policy chooses the actions")
    if args.action_std is not None and not args.action_std > 0:
        raise SystemExit(f"--action-std must be > 0, got {args.action_std}")
    if args.settle is None:
        args.settle = 200 if args.policy is not None else 0
    if args.policy is not None:
        actions, policy_map = _policy_source(args.policy)
        if args.map is not None and [m.lower() for m in args.map] != [policy_map]:
            raise SystemExit(f"--map {' '.join(args.map)}: the policy's input is the {policy_map} map")
        args.map = [policy_map]
    if args.settle < 0:
        raise SystemExit(f"--settle must be >= 0, got {args.settle}")
    if args.settle:
        actions += f" after {args.settle} steps"
    maps = []
    for m in args.map or ["26x16"]:
        try:
            spec = MapSpec.parse(m.lower())
        except ValueError as err:
            raise SystemExit(f"--map: {err}") from None
        maps.append((spec.rows, spec.cols))
    isolate = args.isolate if args.isolate != "auto" else ("yes" if device.startswith("cuda") else "no")
    commit, card = git_commit(), device_name(device)
    command = "python -m deltaloco.bench env " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    rows: list[dict] = []
    out = Path(args.out)
    for h, w in maps:
        for n in args.num_envs:

            def emit(mode: str, fields: dict, h: int = h, w: int = w, n: int = n) -> None:
                row = {
                    "num_envs": n,
                    "map": f"{h}x{w}",
                    "cuda_graph": mode,
                    "device": device,
                    "card": card,
                    "commit": commit,
                    "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                    "command": command,
                    "overrides": list(args.overrides),
                    "actions": actions,
                    **fields,
                }
                rows.append(row)
                rate = row.get("env_steps_per_s")
                print(
                    f"[bench env] {h}x{w} num_envs={n} {mode}: "
                    + (f"{rate:,.0f} env-steps/s" if rate else str(row.get("error"))),
                    flush=True,
                )
                write(rows, out)  # after every setting: a run cut short keeps what it measured

            if isolate == "no":
                _measure_here(args, device, h, w, n, emit)
            elif isolate == "setting":
                for mode in _settings(args):
                    _measure_in_subprocess(args, device, h, w, n, [mode], emit)
            else:
                _measure_in_subprocess(args, device, h, w, n, _settings(args), emit)
