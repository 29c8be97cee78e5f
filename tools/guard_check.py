"""Random actions on one terrain type: how often the ``implausible_state`` guard trips, and the largest
base and joint speeds seen (docs/environment.md "Terminations").

    python tools/guard_check.py --terrain grid_stones --envs 256 --steps 2000 --scale 3.0 [--device cpu]
"""

from __future__ import annotations

import argparse
import time

import torch

from deltaloco.config import compose
from deltaloco.envs import make_env


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--terrain", default="grid_stones", help="a training terrain type of conf/terrain")
    p.add_argument("--envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--scale", type=float, default=3.0, help="std of the random actions [action units]")
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    types = [t for t, n in compose([]).terrain.grid.columns.items() if n > 0]
    if args.terrain not in types:
        p.error(f"unknown --terrain {args.terrain!r}; valid: {types}")
    columns = [f"terrain.grid.columns.{t}={int(t == args.terrain)}" for t in types]
    cfg = compose([*columns, "terrain.grid.stages=[1,2]", "terrain.grid.border=0.5"])
    torch.manual_seed(0)
    env = make_env(cfg, args.device, num_envs=args.envs)
    k = env.terminations.names.index("implausible_state")
    trips = failures = 0
    max_v = max_qd = 0.0
    start = time.time()
    for _ in range(args.steps):
        env.step(args.scale * torch.randn(args.envs, 12, device=args.device))
        trips += int(env.terminations.flags[k].sum())
        failures += int(env.failed_buf.sum())
        max_v = max(max_v, float(env.base_lin_vel_w.norm(dim=-1).max()))
        max_qd = max(max_qd, float(env.joint_vel.abs().max()))
    print(
        f"{args.terrain}: {args.envs} envs x {args.steps} steps, action std {args.scale}: {trips} guard trips, "
        f"{failures} failures, largest base speed {max_v:.2f} m/s, joint speed {max_qd:.1f} rad/s "
        f"({time.time() - start:.0f} s)"
    )


if __name__ == "__main__":
    main()
