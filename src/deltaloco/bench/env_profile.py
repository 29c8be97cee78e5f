"""``python -m deltaloco.bench env-profile``: where one policy step of the training env goes, part by part.

One env (``--num-envs``, ``--map``, full training terrain, random actions in [-1, 1], resets included) and,
per part of the step (``deltaloco.envs.step_profile.STEP_PARTS``: physics substeps, substep state, rewards,
terminations, curriculum, resets, elevation maps, observations and noise, outputs, the NaN check):

- ``eager``: exclusive wall time per policy step with the device synchronised at every part boundary
  (launches and execution; the substeps stepped by newton's and mujoco_warp's Python code);
- ``eager, physics replayed``: the same with each substep replayed as the simulator's graph;
- ``graph`` (cuda): the part alone captured as a CUDA graph and replayed (its GPU time inside a step graph;
  ``physics``: the simulator's substep graph, 4 replays);
- ``torch ops`` / ``warp launches``: work per policy step (operators that run a kernel; warp kernels, or graph
  replays, launched), each a few microseconds of GPU time however small its tensors;

then the whole step unsynchronised in each ``env.cuda_graph`` mode (``off``, ``physics``, ``step``; in this
process, ``step`` last) and the physics-only ceiling; the host syncs of one step (counted calls, and on cuda
torch's sync debug mode); the solver's load (contacts, constraint rows, iterations) against its capacities.
Prints the table and writes ``env_profile.md`` and ``env_profile.json`` into ``--out`` (default ``runs/bench``).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import torch

from deltaloco.bench import provenance
from deltaloco.obs_layout import MapSpec


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _random_steps(env, k: int) -> None:  # noqa: ANN001
    for _ in range(k):
        env.step(2.0 * torch.rand(env.num_envs, 12, device=env.device) - 1.0)


def _timed_parts(env, steps: int) -> dict[str, float]:  # noqa: ANN001
    """ms per policy step of every part, synchronised at every boundary (eager)."""
    from deltaloco.envs.step_profile import StepTimer

    env.step_timer = StepTimer(env.device)
    try:
        _random_steps(env, steps)
        return {k: 1e3 * v / steps for k, v in env.step_timer.seconds.items()}
    finally:
        env.step_timer = None


def _part_callables(env) -> dict[str, Callable[[], None]]:  # noqa: ANN001
    """What one policy step does in each part (for capturing the part alone)."""
    n, d = env.num_envs, env.device
    # the steady-state reset rate of 4 s episodes: 1 in max_episode_length envs per step
    mask = torch.arange(n, device=d) % env.max_episode_length == 0

    def substep_state() -> None:
        for _ in range(env.substeps):
            env._substep_state()

    def rewards() -> None:
        for _ in range(env.substeps):
            env.rewards.accumulate(env)
        env.rewards.compute(env.failed_buf)

    def curriculum() -> None:
        env.curriculum.end_episodes(
            mask,
            command=env.commands,
            episode_time=(env.episode_length_buf - env.episode_start_buf).float() * env.policy_dt,
            displacement_xy=env.base_pos_w[:, :2] - env.start_pos_w[:, :2],
            failed=env.failed_buf,
        )

    def maps() -> None:
        env.map_noise.advance(env.policy_dt)
        env._sample_maps()

    return {
        "substep_state": substep_state,
        "rewards": rewards,
        "terminations": lambda: env.terminations.compute(env),
        "curriculum": curriculum,
        "resets": lambda: env._reset_envs(mask),
        "elevation_map": maps,
        "observations": env._write_proprioception,
    }


def _graph_ms(env, fn: Callable[[], None], reps: int) -> float:  # noqa: ANN001
    """GPU ms of ``fn`` captured alone as a CUDA graph (warp's kernels on torch's capture stream)."""
    fn()
    torch.cuda.synchronize(env.device)
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph), env.sim.external_capture():
        fn()
    graph.replay()
    start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
    torch.cuda.synchronize(env.device)
    start.record()
    for _ in range(reps):
        graph.replay()
    end.record()
    torch.cuda.synchronize(env.device)
    return start.elapsed_time(end) / reps


def _physics_graph_ms(env, reps: int) -> float:  # noqa: ANN001
    """GPU ms of the 4 substeps of a policy step, replayed as the simulator's graph (CUDA events)."""
    sim = env.sim
    if sim.graph is None:
        sim.capture()
    start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
    torch.cuda.synchronize(env.device)
    start.record()
    for _ in range(reps):
        for _ in range(env.substeps):
            sim.substep(env.q_des)
    end.record()
    torch.cuda.synchronize(env.device)
    return start.elapsed_time(end) / reps


def _host_syncs(env) -> dict[str, int]:  # noqa: ANN001
    """Syncing calls of one step (NaN check off), and on cuda the syncs torch's debug mode reports."""
    from deltaloco.envs.sync_guard import count_host_syncs

    interval, env.nan_check_interval = env.nan_check_interval, 10**9
    try:
        with count_host_syncs() as calls:
            _random_steps(env, 1)
        out = {"calls": sum(calls.values()), **{f"calls: {k}": v for k, v in calls.items()}}
        if env.device.type == "cuda":
            torch.cuda.set_sync_debug_mode("warn")
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    _random_steps(env, 1)
            finally:
                torch.cuda.set_sync_debug_mode("default")
            out["torch sync debug mode"] = sum("synchroniz" in str(w.message) for w in caught)
        return out
    finally:
        env.nan_check_interval = interval


def _solver_load(env) -> dict[str, float]:  # noqa: ANN001
    d, n = env.sim.solver.mjw_data, env.num_envs
    nefc = torch.as_tensor(d.nefc.numpy()).float()
    niter = torch.as_tensor(d.solver_niter.numpy()).float()
    return {
        "contacts_per_env": int(d.nacon.numpy()[0]) / n,
        "nconmax_per_env": int(d.naconmax) / n,
        "rows_mean": float(nefc.mean()),
        "rows_max": int(nefc.max()),
        "njmax": int(d.njmax),
        "iterations_mean": float(niter.mean()),
        "iterations_max": int(niter.max()),
        "iterations_cap": int(env.sim.solver.mjw_model.opt.iterations),
        "ls_iterations_cap": int(env.sim.solver.mjw_model.opt.ls_iterations),
    }


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m deltaloco.bench env-profile", description=__doc__)
    ap.add_argument("--device", default="auto", help="cuda, cpu or auto")
    ap.add_argument("--num-envs", type=int, default=4096)
    ap.add_argument("--map", default="41x25", help="HxW map size")
    ap.add_argument("--steps", type=int, default=30, help="policy steps per measurement")
    ap.add_argument("--warmup", type=int, default=10, help="untimed steps first (compiles, graph capture)")
    ap.add_argument("--out", default="runs/bench")
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. env.solver.njmax=1024")
    args = ap.parse_args(list(argv) if argv is not None else None)

    from deltaloco.bench.env import _time_env
    from deltaloco.config import compose, resolve_device
    from deltaloco.envs import make_env
    from deltaloco.envs.step_profile import STEP_PARTS, StepCounter

    device = resolve_device(args.device)
    spec = MapSpec.parse(args.map.lower())
    cfg = compose([f"map.rows={spec.rows}", f"map.cols={spec.cols}", "env.cuda_graph=off", *args.overrides])
    t0 = time.perf_counter()
    env = make_env(cfg, device, num_envs=args.num_envs)
    build_s = time.perf_counter() - t0
    cuda, n = env.device.type == "cuda", env.num_envs
    torch.manual_seed(0)
    with torch.inference_mode():
        _random_steps(env, args.warmup)
        syncs = {"eager": _host_syncs(env)}
        with StepCounter() as counter:
            env.step_timer = counter
            _random_steps(env, 1)
        env.step_timer = None
        eager = _timed_parts(env, args.steps)
        env.sim.capture()
        syncs["physics replayed"] = _host_syncs(env)
        replayed = _timed_parts(env, args.steps)
        graphs: dict[str, float | str] = {}
        if cuda:
            graphs["physics"] = _physics_graph_ms(env, args.steps)
            for name, fn in _part_callables(env).items():
                try:
                    graphs[name] = _graph_ms(env, fn, args.steps)
                except Exception as err:  # noqa: BLE001 - a part that does not capture is reported, not fatal
                    graphs[name] = f"{type(err).__name__}: {err}"[:200]
        load = _solver_load(env)
    whole: dict[str, dict] = {}
    timing = argparse.Namespace(steps=args.steps, warmup=args.warmup, settle=0, action_std=None)
    for mode in ("off", "physics", "physics-only", *(["step"] if cuda else [])):
        try:
            whole[mode] = _time_env(env, mode, timing, device)
        except Exception as err:  # noqa: BLE001
            whole[mode] = {"env_steps_per_s": None, "error": f"{type(err).__name__}: {err}"[:300]}
        print(f"[env-profile] whole step {mode}: {whole[mode]}", flush=True)

    rows = []
    for part in STEP_PARTS:
        g = graphs.get(part)
        rows.append(
            {
                "part": part,
                "eager_ms": eager.get(part, 0.0),
                "replayed_ms": replayed.get(part, 0.0),
                "graph_ms": g if isinstance(g, float) else None,
                "graph_error": g if isinstance(g, str) else None,
                "torch_ops": counter.torch_ops.get(part, 0),
                "warp_launches": counter.warp_launches.get(part, 0),
            }
        )
    record = {
        **provenance("env-profile", argv, device),
        "num_envs": n,
        "map": args.map,
        "overrides": args.overrides,
        "steps": args.steps,
        "build_s": build_s,
        "parts": rows,
        "whole_step": whole,
        "host_syncs_per_step": syncs,
        "solver_load": load,
    }
    text = render(record)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "env_profile.json").write_text(json.dumps(record, indent=2) + "\n")
    (out / "env_profile.md").write_text(text)
    print(text)


def render(r: dict) -> str:
    """The markdown report of a :func:`main` record."""
    total = sum(p["eager_ms"] for p in r["parts"]) or 1.0

    def ms(v: float | None) -> str:
        return "—" if v is None else f"{v:.3f}"

    lines = [
        "# Where a policy step goes",
        "",
        f"`{r['command']}`; {r['card']} ({r['device']}); commit {r['commit']}; {r['date']}.",
        f"{r['num_envs']} envs, map {r['map']}, full training terrain, {r['steps']} random-action policy steps "
        f"per measurement (4 substeps each), resets included; overrides: {' '.join(r['overrides']) or 'none'}.",
        "",
        "| part | eager ms/step (synced) | share | eager, physics replayed | graph ms/step (alone) | torch ops/step | warp launches/step (eager) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for p in r["parts"]:
        graph = ms(p["graph_ms"]) if not p.get("graph_error") else "fails"
        lines.append(
            f"| {p['part']} | {p['eager_ms']:.3f} | {p['eager_ms'] / total:.1%} | {p['replayed_ms']:.3f} | "
            f"{graph} | {p['torch_ops']} | {p['warp_launches']} |"
        )
    graphs = [p["graph_ms"] for p in r["parts"] if p["graph_ms"] is not None]
    lines.append(
        f"| **sum** | {total:.3f} | 100% | {sum(p['replayed_ms'] for p in r['parts']):.3f} | "
        f"{sum(graphs):.3f} | {sum(p['torch_ops'] for p in r['parts'])} | "
        f"{sum(p['warp_launches'] for p in r['parts'])} |"
    )
    lines += [
        "",
        "Whole step, unsynchronised:",
        "",
        "| mode | env-steps/s | ms/step | note |",
        "|---|---:|---:|---|",
    ]
    for mode, v in r["whole_step"].items():
        note = (
            v.get("error")
            or v.get("fallback")
            or (f"solver loop {v['solver_loop']}" if v.get("solver_loop") else "")
        )
        rate, step_ms = v.get("env_steps_per_s"), v.get("ms_per_step")
        lines.append(
            f"| {mode} | {'—' if rate is None else f'{rate:,.0f}'} | {'—' if step_ms is None else f'{step_ms:.2f}'} | "
            f"{str(note).replace('|', '/')} |"
        )
    s, load = r["host_syncs_per_step"], r["solver_load"]
    lines += [
        "",
        "Host syncs in one step (NaN check off; counted calls, on cuda also torch's sync debug mode): "
        + "; ".join(f"{mode}: " + ", ".join(f"{k} {v}" for k, v in c.items()) for mode, c in s.items())
        + ". Eager on cuda, mujoco_warp's solver loop reads its condition back after every iteration "
        "(`wp.synchronize_stream`); a replayed graph does not. The NaN check (every `nan_check_interval` "
        "steps on cuda) is one sync.",
        "",
        f"Solver load at the end: {load['contacts_per_env']:.1f} contacts per env of a pool of "
        f"{load['nconmax_per_env']:.0f}; constraint rows per env mean {load['rows_mean']:.1f}, max "
        f"{load['rows_max']} of njmax {load['njmax']}; solver iterations mean {load['iterations_mean']:.2f}, "
        f"max {load['iterations_max']} of {load['iterations_cap']} (ls_iterations {load['ls_iterations_cap']}).",
        f"Build: {r['build_s']:.0f} s.",
        "",
    ]
    return "\n".join(lines)
