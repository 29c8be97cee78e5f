"""How much heightfield-collision work each robot geom makes, per kind of actions (a CPU diagnostic).

``python tools/hfield_queries.py [--actions uniform|normal|policy] [--std 3.0] [--policy RUN] [--num-envs 64]
[--settle 100] [--steps 30] [overrides ...]`` steps the training env on the CPU and, after ``--settle`` steps,
counts for every (robot geom, heightfield block) pair that passes mujoco_warp's heightfield filter the prism
queries its ``ccd_hfield`` kernel runs: the cells of the heightfield under the geom's bounding box, two
triangular prisms each, minus the prisms whose three top vertices lie below the geom's lowest point. Each
query is one GJK (and, for penetrating prisms, EPA) solve, run one after another by the pair's thread, so on
a GPU the pair with the most queries sets how long its kernel runs, while on a CPU only the sum counts.

Prints, per geom type (sphere: feet; capsule: thighs and shanks; cylinder: hips; box: base), the pairs per
world and the queries per pair (mean, 99th percentile, max) and per world. A numpy copy of the kernel's
subgrid loop (mujoco_warp ``collision_convex.ccd_hfield_kernel``, ``_hfield_filter``), not a measurement of
it: it ignores the cap of 50 contacts per pair (``mjMAXCONPAIR``) that ends a pair's loop early.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

GEOMS = {2: "sphere", 3: "capsule", 5: "cylinder", 6: "box"}
"""mujoco GeomType values of the robot's geoms (1 is the heightfield)."""


def half_extents(kind: int, size: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(3,) half-extents [m] of a geom's bounding box in a frame where its rotation is ``rot`` (3, 3)."""
    if kind == 2:
        return np.full(3, size[0])
    if kind == 3:
        return np.abs(rot[:, 2]) * size[1] + size[0]
    if kind == 5:
        axis = rot[:, 2]
        return np.abs(axis) * size[1] + size[0] * np.sqrt(np.clip(1.0 - axis * axis, 0.0, 1.0))
    if kind == 6:
        return np.abs(rot) @ size
    raise ValueError(f"geom type {kind} is not one of {sorted(GEOMS)}")


def queries(env) -> dict[int, list[int]]:  # noqa: ANN001
    """Prism queries of every filtered (robot geom, heightfield) pair of the current state, by geom type."""
    m, d = env.sim.solver.mjw_model, env.sim.solver.mjw_data
    kind = m.geom_type.numpy()
    size, data_id, margin = m.geom_size.numpy()[0], m.geom_dataid.numpy()[0], m.geom_margin.numpy()[0]
    hsize, nrow, ncol = m.hfield_size.numpy(), m.hfield_nrow.numpy(), m.hfield_ncol.numpy()
    adr, heights = m.hfield_adr.numpy(), m.hfield_data.numpy()
    fields = np.nonzero(kind == 1)[0]
    robot = [g for g in range(len(kind)) if kind[g] in GEOMS]
    xpos, xmat = d.geom_xpos.numpy(), d.geom_xmat.numpy()
    fsize = hsize[data_id[fields]]  # (K, 4): half x, half y, top z, base depth
    out: dict[int, list[int]] = {k: [] for k in GEOMS}
    for w in range(xpos.shape[0]):
        for g in robot:
            rel = xpos[w, g][None, :] - xpos[w, fields]  # the blocks are placed without rotation
            ext = half_extents(int(kind[g]), size[g], xmat[w, g])
            pad = (margin[fields] + margin[g])[:, None]
            lo, hi = rel - ext - pad, rel + ext + pad
            near = (
                (lo[:, 0] <= fsize[:, 0])
                & (hi[:, 0] >= -fsize[:, 0])
                & (lo[:, 1] <= fsize[:, 1])
                & (hi[:, 1] >= -fsize[:, 1])
                & (lo[:, 2] <= fsize[:, 2])
                & (hi[:, 2] >= -fsize[:, 3])
            )
            for j in np.nonzero(near)[0]:
                h = data_id[fields[j]]
                sx, sy, sz = hsize[h][:3]
                rows, cols = int(nrow[h]), int(ncol[h])
                bottom = rel[j, 2] - ext[2]
                xs, ys = 0.5 * (cols - 1) / sx, 0.5 * (rows - 1) / sy
                c0 = max(0, int(np.floor((rel[j, 0] - ext[0] + sx) * xs)))
                c1 = min(cols - 1, int(np.ceil((rel[j, 0] + ext[0] + sx) * xs)))
                r0 = max(0, int(np.floor((rel[j, 1] - ext[1] + sy) * ys)))
                r1 = min(rows - 1, int(np.ceil((rel[j, 1] + ext[1] + sy) * ys)))
                z = heights[adr[h] : adr[h] + rows * cols].reshape(rows, cols)[r0 : r1 + 1, c0 : c1 + 1]
                z = z * sz + pad[j, 0]
                if z.shape[0] < 2 or z.shape[1] < 2:
                    out[int(kind[g])].append(0)
                    continue
                a, b, c, e = z[:-1, :-1], z[1:, :-1], z[:-1, 1:], z[1:, 1:]
                tops = (np.maximum(np.maximum(a, b), c) >= bottom, np.maximum(np.maximum(b, c), e) >= bottom)
                out[int(kind[g])].append(int(tops[0].sum() + tops[1].sum()))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--actions", choices=["uniform", "normal", "policy"], default="uniform")
    p.add_argument("--std", type=float, default=3.0, help="std of --actions normal")
    p.add_argument("--policy", default=None, help="run directory or checkpoint for --actions policy")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--settle", type=int, default=100, help="steps before counting")
    p.add_argument("--steps", type=int, default=30, help="steps counted")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("overrides", nargs="*")
    args = p.parse_args()
    if (args.actions == "policy") != (args.policy is not None):
        p.error("--policy RUN goes with --actions policy, and only with it")
    from deltaloco.config import compose
    from deltaloco.envs import make_env
    from deltaloco.rundir import load_policy

    actor = load_policy(args.policy).actor if args.policy else None
    torch.manual_seed(args.seed)
    n = args.num_envs
    env = make_env(compose(["env.cuda_graph=physics", *args.overrides]), "cpu", num_envs=n)
    counts: dict[int, list[int]] = {k: [] for k in GEOMS}
    with torch.inference_mode():
        obs = env.get_observations()
        for step in range(args.settle + args.steps):
            if actor is not None:
                actions = actor(obs, stochastic_output=True)
            elif args.actions == "normal":
                actions = args.std * torch.randn(n, 12)
            else:
                actions = 2.0 * torch.rand(n, 12) - 1.0
            obs = env.step(actions)[0]
            if step >= args.settle:
                for k, v in queries(env).items():
                    counts[k] += v
    label = args.actions if actor is None else f"policy {args.policy}"
    print(f"{label}: {n} envs, {args.steps} steps counted after {args.settle}")
    for k, v in counts.items():
        if not v:
            continue
        q = np.asarray(v)
        print(
            f"  {GEOMS[k]:8s} pairs/world {len(q) / args.steps / n:5.2f}  queries/pair mean {q.mean():6.1f} "
            f"p99 {np.percentile(q, 99):6.0f} max {q.max():5d}  queries/world {q.sum() / args.steps / n:7.1f}"
        )


if __name__ == "__main__":
    main()
