"""How a policy's episodes fail: one line per ``base_or_thigh_contact`` failure with the state of the
policy step before it (docs/terrain.md "Pits" and "Layout").

    python tools/fall_probe.py runs/gpu/delta-26x16-standard-s0 --iteration 124 [--set KEY=VALUE ...]
    python tools/fall_probe.py --random 1.0                 # N(0, scale^2) actions on the default grid

Per failure: terrain type, which failing body touched (base or a thigh), base offset from its spawn point
[m], base tilt [rad], base height above the terrain under it [m], each foot's height above the terrain
under it [m] (FL, FR, RL, RR) and the terrain height under each foot [m] (about -1 over a pit).
Sampled actions, CPU; nothing is written.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import sys

import torch


@contextlib.contextmanager
def _policy(args: argparse.Namespace):
    """Yield ``(env, act)``: the checkpoint's runner on a fresh env, or random actions on the default grid."""
    if args.target is None:
        from deltaloco.config import compose
        from deltaloco.envs import make_env

        env = make_env(compose(list(args.overrides)), "cpu", num_envs=args.envs)
        yield env, lambda obs: args.random * torch.randn(env.num_envs, 12)
        return
    from deltaloco.analysis.checkpoint_runner import checkpoint_runner

    with checkpoint_runner(
        args.target, envs=args.envs, iteration=args.iteration, overrides=args.overrides
    ) as loaded:
        yield loaded.env, loaded.runner.alg.act


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tools/fall_probe.py", description=__doc__.split("\n")[0])
    p.add_argument("target", nargs="?", help="a run directory or checkpoint (omit with --random)")
    p.add_argument("--iteration", type=int, default=None)
    p.add_argument("--random", type=float, default=None, help="random actions of this std instead")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    if (args.target is None) == (args.random is None):
        p.error("give either a run directory / checkpoint or --random <std>")
    torch.manual_seed(args.seed)
    try:
        return _probe(args)
    except (FileNotFoundError, ValueError) as err:  # no such run, a checkpoint that does not load
        p.exit(2, f"{p.prog}: error: {err}\n")


def _probe(args: argparse.Namespace) -> int:
    counts: collections.Counter = collections.Counter()
    with _policy(args) as (env, act), torch.inference_mode():
        k = env.terminations.names.index("base_or_thigh_contact")
        bodies = [env.sim.robot.undesired_contact_bodies[j] for j in env.failure_body_index.tolist()]
        types = env.terrain_map.type_names
        obs = env.get_observations()
        print(
            "type | body | from spawn [m] | tilt [rad] | base above terrain [m] | feet above terrain | terrain under feet"
        )
        for _ in range(args.steps):
            ty = env.curriculum.terrain_type.clone()
            offset = env.base_pos_w[:, :2] - env.tile_spawn_xy[env.tile_index]
            tilt = torch.acos((-env.projected_gravity[:, 2]).clamp(-1, 1))
            base_h = env.base_pos_w[:, 2] - env.terrain.height(env.base_pos_w[:, None, :2])[:, 0]
            under = env.terrain.height(env.foot_pos_w[..., :2])
            feet = env.foot_pos_w[..., 2] - under
            obs, *_ = env.step(act(obs))
            for i in env.terminations.flags[k].nonzero().flatten().tolist():
                touched = [b for b, c in zip(bodies, env.failure_contact[i].tolist()) if c]
                counts[types[int(ty[i])]] += 1
                print(
                    f"{types[int(ty[i])]} | {','.join(touched)} | {[round(v, 2) for v in offset[i].tolist()]} | "
                    f"{float(tilt[i]):.2f} | {float(base_h[i]):.3f} | {[round(v, 3) for v in feet[i].tolist()]} | "
                    f"{[round(v, 2) for v in under[i].tolist()]}"
                )
    print("base/thigh-contact failures per terrain:", dict(counts), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
