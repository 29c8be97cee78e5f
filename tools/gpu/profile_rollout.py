"""Where a rollout step of training goes on the GPU (a diagnostic, not a benchmark table).

``python tools/gpu/profile_rollout.py [--device cuda] [--num-envs 4096] [--steps 24] [overrides ...]``
builds the training env and runner of the composed config (Hydra overrides, e.g. ``encoder=ame
encoder.attention=folded env.cuda_graph=step``), trains one iteration (kernel compilation, graph
capture), then runs ``--steps`` rollout steps as rsl-rl's ``learn`` does (the policy's ``act``, the env
step, PPO's ``process_env_step``, the logger's per-step bookkeeping) under torch.profiler, and prints per
part: host time and the part's span on the device's timeline (from its first kernel's start to its last
kernel's end), then the device time of all kernels as a share of the wall time (near 100 %: the device
sets the pace; well under: the host does) and the top kernels. It is the collect phase of an iteration,
without the final value bootstrap (``compute_returns``).
"""

from __future__ import annotations

import argparse
import collections
import tempfile
import time
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile, record_function

from deltaloco.config import compose, rsl_rl_config
from deltaloco.rl.runner import DeltaRunner
from deltaloco.rundir import MetricsTable
from deltaloco.train import build_env

PARTS = ("act", "env.step", "process_env_step", "logger")


def convex_pair_names() -> dict[str, str]:
    """``{kernel name: "hfield-capsule", ...}`` for the convex-collision kernels mujoco_warp built in this
    process: their builders take the two geom types first, and the kernel's name (the one a profiler shows,
    ``Kernel.get_mangled_name``) ends in a hash of those arguments, so the name alone does not say which
    pair it collides."""
    from mujoco_warp._src import warp_util
    from mujoco_warp._src.types import GeomType

    names = {}
    for key, kernel in warp_util._KERNEL_CACHE.items():
        if key[-2] != "mujoco_warp._src.collision_convex" or not hasattr(kernel, "get_mangled_name"):
            continue
        try:
            pair = f"{GeomType(key[0]).name.lower()}-{GeomType(key[1]).name.lower()}"
        except (ValueError, TypeError):
            continue
        names[kernel.get_mangled_name()] = pair
    return names


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda")
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--steps", type=int, default=24)
    p.add_argument("overrides", nargs="*")
    args = p.parse_args()
    cfg = compose([f"env.num_envs={args.num_envs}", *args.overrides])
    env = build_env(cfg, args.device)
    run_dir = Path(tempfile.mkdtemp(prefix="profile-rollout-"))
    runner = DeltaRunner(
        env, rsl_rl_config(cfg) | {"save_interval": 10**9}, run_dir=run_dir, device=args.device, print_every=1
    )
    runner.open_records(status={}, metrics=MetricsTable(run_dir / "metrics.csv"))
    t0 = time.perf_counter()
    runner.learn(1)  # warm-up: compilation, graph capture, first allocations
    print(f"warm-up iteration: {time.perf_counter() - t0:.1f} s", flush=True)
    alg, logger = runner.alg, runner.logger
    obs = env.get_observations().to(args.device)
    alg.train_mode()
    cuda = torch.device(args.device).type == "cuda"
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])

    def steps(n: int, obs):  # noqa: ANN001, ANN202
        with torch.inference_mode():
            for _ in range(n):
                with record_function("act"):
                    actions = alg.act(obs)
                with record_function("env.step"):
                    obs, rewards, dones, extras = env.step(actions.to(env.device))
                with record_function("process_env_step"):
                    alg.process_env_step(obs, rewards, dones, extras)
                with record_function("logger"):
                    logger.process_env_step(rewards, dones, extras, None)
        return obs

    horizon = alg.storage.num_transitions_per_env
    if not 0 < args.steps <= horizon:
        p.error(f"--steps must be in [1, {horizon}] (train.runner.num_steps_per_env), got {args.steps}")
    alg.storage.clear()
    obs = steps(min(2, horizon), obs)  # out of the profile: the first steps after the warm-up's update
    alg.storage.clear()
    if cuda:
        torch.cuda.synchronize()
    with profile(activities=activities) as prof:
        t0 = time.perf_counter()
        obs = steps(args.steps, obs)
        if cuda:
            torch.cuda.synchronize()
        wall = time.perf_counter() - t0
    per_step = wall / args.steps * 1e3
    cuda_type = torch.autograd.DeviceType.CUDA
    host = collections.Counter()  # host time inside each part's record_function [us]
    span = collections.Counter()  # the part's range on the device's timeline (a GPU user annotation) [us]
    kernels = collections.Counter()  # device time of each kernel [us]; the annotations are not kernels
    for evt in prof.events():
        dur = evt.time_range.elapsed_us()
        if evt.name in PARTS:
            (span if evt.device_type == cuda_type else host)[evt.name] += dur
        elif evt.device_type == cuda_type:
            kernels[evt.name[:90]] += dur
    print(
        f"\n{args.steps} rollout steps of {env.num_envs} envs on {args.device}: {per_step:.2f} ms/step (wall)"
    )
    print(f"{'part':<18}{'host ms/step':>14}{'device span ms/step':>21}")
    for part in PARTS:
        print(f"{part:<18}{host[part] / 1e3 / args.steps:>14.2f}{span[part] / 1e3 / args.steps:>21.2f}")
    if cuda:
        busy = sum(kernels.values())
        share = busy / 1e3 / (wall * 1e3)
        print(f"kernels: {busy / 1e3 / args.steps:.2f} ms/step of device time = {share:.0%} of the wall time")
        print("top kernels (ms/step):")
        pairs = convex_pair_names()
        for name, us in kernels.most_common(12):
            pair = next((label for key, label in pairs.items() if name.startswith(key)), "")
            print(f"  {us / 1e3 / args.steps:8.3f}  {name}{f'  [{pair}]' if pair else ''}")
    print(f"(run directory of the warm-up: {run_dir})")


if __name__ == "__main__":
    main()
