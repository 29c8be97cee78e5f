"""Warp kernel of the reward terms' per-substep accumulation (``RewardManager.accumulate``), one thread per env.

The torch terms of :mod:`deltaloco.envs.rewards` are the reference and the definition; this module computes
the same weighted terms, with the same float32 operations per term, in one launch per substep instead of
~100 small torch kernels (the largest share of an env step after the physics inside the step's CUDA graph:
results/bench/env_profile.md). Only the terms in :data:`KERNEL_TERMS` have a kernel counterpart; a reward
config with any other term (or more than one ``foot_edge``) runs on the torch terms
(:meth:`FusedRewardTerms.of` returns None). Sums over joints and feet run in index order, which float32
rounding may tell apart from torch's vectorised reductions (tests/envs/test_reward_kernels.py bounds it).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import torch
import warp as wp

from deltaloco.envs import rewards
from deltaloco.warp_streams import warp_stream

wp.set_module_options({"enable_backward": False})  # forward only: no gradient flows through a reward

KERNEL_TERMS: dict[Callable, tuple[int, tuple[str, ...]]] = {
    rewards.lin_vel_tracking: (0, ("sigma",)),
    rewards.ang_vel_tracking: (1, ("sigma",)),
    rewards.torque: (2, ()),
    rewards.joint_speed: (3, ()),
    rewards.action_smoothness: (4, ("second_order",)),
    rewards.orientation: (5, ("tolerance",)),
    rewards.base_motion: (6, ("roll_pitch_rate",)),
    rewards.foot_slip: (7, ()),
    rewards.prolonged_stance: (8, ("threshold", "min_command")),
    rewards.undesired_contacts: (9, ()),
    rewards.foot_edge: (10, ()),  # its radius and point count make the ring (FusedRewardTerms.ring)
    rewards.foot_in_gap: (11, ()),
}
"""Reference term -> (kernel term id, its parameters in the order the kernel reads them)."""

MAX_PARAMS = 2


@wp.struct
class SteppableGrid:
    """``HeightQuery``'s steppable table: ``cells (ny * nx,)`` row-major, origin ``(ox, oy)`` and spacing
    ``res`` [m]."""

    cells: wp.array[wp.bool]
    nx: int
    ny: int
    ox: float
    oy: float
    res: float


@wp.func
def _steppable(x: float, y: float, grid: SteppableGrid) -> bool:
    """``HeightQuery.steppable_at``: the nearest grid point (ties to even, as ``torch.round``), clamped."""
    u = wp.clamp((x - grid.ox) / grid.res, 0.0, float(grid.nx - 1))
    v = wp.clamp((y - grid.oy) / grid.res, 0.0, float(grid.ny - 1))
    return grid.cells[int(wp.rint(v)) * grid.nx + int(wp.rint(u))]


@wp.func
def _sum_squares(x: wp.array2d[float], e: int) -> float:
    total = wp.float32(0.0)
    for j in range(x.shape[1]):
        total += x[e, j] * x[e, j]
    return total


@wp.func
def _action_smoothness(
    a: wp.array2d[float], p: wp.array2d[float], pp: wp.array2d[float], e: int, second_order: float
) -> float:
    d1 = wp.float32(0.0)
    d2 = wp.float32(0.0)
    for j in range(a.shape[1]):
        u = a[e, j] - p[e, j]
        w = a[e, j] - 2.0 * p[e, j] + pp[e, j]
        d1 += u * u
        d2 += w * w
    return d1 + second_order * d2


@wp.func
def _foot_slip(contact: wp.array2d[wp.bool], foot_vel: wp.array3d[float], e: int) -> float:
    total = wp.float32(0.0)
    for f in range(contact.shape[1]):
        if contact[e, f]:
            total += foot_vel[e, f, 0] * foot_vel[e, f, 0] + foot_vel[e, f, 1] * foot_vel[e, f, 1]
    return total


@wp.func
def _prolonged_stance(
    commands: wp.array2d[float], stance: wp.array2d[float], e: int, threshold: float, min_command: float
) -> float:
    c0 = commands[e, 0]
    c1 = commands[e, 1]
    total = wp.float32(0.0)
    if wp.sqrt(c0 * c0 + c1 * c1) + wp.abs(commands[e, 2]) > min_command:
        for f in range(stance.shape[1]):
            total += wp.max(stance[e, f] - threshold, 0.0)
    return total


@wp.func
def _count(flags: wp.array2d[wp.bool], e: int) -> float:
    total = wp.float32(0.0)
    for b in range(flags.shape[1]):
        if flags[e, b]:
            total += 1.0
    return total


@wp.func
def _foot_edge(
    contact: wp.array2d[wp.bool],
    foot_pos: wp.array3d[float],
    ring: wp.array2d[float],
    grid: SteppableGrid,
    e: int,
) -> float:
    total = wp.float32(0.0)
    for f in range(contact.shape[1]):
        off = wp.float32(0.0)
        for p in range(ring.shape[0]):
            x = foot_pos[e, f, 0] + ring[p, 0]
            y = foot_pos[e, f, 1] + ring[p, 1]
            if not _steppable(x, y, grid):
                off += 1.0
        if contact[e, f]:
            total += off / float(ring.shape[0])
    return total


@wp.func
def _foot_in_gap(
    contact: wp.array2d[wp.bool],
    foot_pos: wp.array3d[float],
    grid: SteppableGrid,
    e: int,
) -> float:
    total = wp.float32(0.0)
    for f in range(contact.shape[1]):
        gap = not _steppable(foot_pos[e, f, 0], foot_pos[e, f, 1], grid)
        if contact[e, f] and gap:
            total += 1.0
    return total


@wp.kernel
def accumulate_kernel(
    term_ids: wp.array[wp.int32],
    weights: wp.array[float],
    params: wp.array2d[float],
    ring: wp.array2d[float],
    commands: wp.array2d[float],
    lin_vel_b: wp.array2d[float],
    ang_vel_b: wp.array2d[float],
    gravity_b: wp.array2d[float],
    joint_vel: wp.array2d[float],
    joint_torque: wp.array2d[float],
    actions: wp.array2d[float],
    prev_actions: wp.array2d[float],
    prev_prev_actions: wp.array2d[float],
    foot_pos: wp.array3d[float],
    foot_vel: wp.array3d[float],
    foot_contact: wp.array2d[wp.bool],
    stance_time: wp.array2d[float],
    undesired: wp.array2d[wp.bool],
    grid: SteppableGrid,
    sums: wp.array2d[float],
):
    """``sums[k, e] += weights[k] * term_k(env e)`` for every configured term ``k``."""
    e = wp.tid()
    for k in range(term_ids.shape[0]):
        t = term_ids[k]
        a = params[k, 0]
        val = wp.float32(0.0)
        if t == 0:  # lin_vel_tracking
            dx = commands[e, 0] - lin_vel_b[e, 0]
            dy = commands[e, 1] - lin_vel_b[e, 1]
            val = wp.exp(-(dx * dx + dy * dy) / a)
        if t == 1:  # ang_vel_tracking
            dz = commands[e, 2] - ang_vel_b[e, 2]
            val = wp.exp(-(dz * dz) / a)
        if t == 2:
            val = _sum_squares(joint_torque, e)
        if t == 3:
            val = _sum_squares(joint_vel, e)
        if t == 4:
            val = _action_smoothness(actions, prev_actions, prev_prev_actions, e, a)
        if t == 5:  # orientation
            over = wp.max(wp.acos(wp.clamp(-gravity_b[e, 2], -1.0, 1.0)) - a, 0.0)
            val = over * over
        if t == 6:  # base_motion
            vz = lin_vel_b[e, 2]
            wx = ang_vel_b[e, 0]
            wy = ang_vel_b[e, 1]
            val = vz * vz + a * (wx * wx + wy * wy)
        if t == 7:
            val = _foot_slip(foot_contact, foot_vel, e)
        if t == 8:
            val = _prolonged_stance(commands, stance_time, e, a, params[k, 1])
        if t == 9:
            val = _count(undesired, e)
        if t == 10:
            val = _foot_edge(foot_contact, foot_pos, ring, grid, e)
        if t == 11:
            val = _foot_in_gap(foot_contact, foot_pos, grid, e)
        sums[k, e] = sums[k, e] + weights[k] * val


def _parameters(term: partial) -> dict[str, Any]:
    """The term's keyword arguments: its defaults, overridden by the configured ``params``."""
    sig = inspect.signature(term.func)
    values = {n: p.default for n, p in sig.parameters.items() if p.default is not inspect.Parameter.empty}
    return values | dict(term.keywords)


class FusedRewardTerms:
    """The configured terms as one warp launch per substep: :meth:`accumulate` adds what
    ``RewardManager.accumulate`` adds to ``sums (K, N)``. Built by :meth:`of`."""

    def __init__(
        self, *, term_ids: Sequence[int], weights: Sequence[float], params: torch.Tensor, ring: torch.Tensor
    ) -> None:
        device = params.device
        self.term_ids = torch.tensor(list(term_ids), dtype=torch.int32, device=device)
        self.weights = torch.tensor(list(weights), dtype=torch.float32, device=device)
        self.params = params
        self.ring = ring
        self._views: tuple | None = None

    @classmethod
    def of(cls, terms: Sequence[tuple[str, float, partial]], device: torch.device) -> FusedRewardTerms | None:
        """The kernel for ``terms`` (``RewardManager``'s ``(name, weight, partial(term, **params))`` in
        row order), or None when one of them has no kernel counterpart (or two ask for a ``foot_edge``
        ring)."""
        ids, weights, rows, ring = [], [], [], None
        for _, weight, term in terms:
            if not isinstance(term, partial) or term.func not in KERNEL_TERMS:
                return None
            tid, names = KERNEL_TERMS[term.func]
            values = _parameters(term)
            if term.func is rewards.foot_edge:
                if ring is not None:
                    return None
                ring = rewards._ring(float(values["radius"]), int(values["num_points"]), device)
            ids.append(tid)
            weights.append(float(weight))
            rows.append([float(values[n]) for n in names] + [0.0] * (MAX_PARAMS - len(names)))
        params = torch.tensor(rows, dtype=torch.float32, device=device).reshape(len(rows), MAX_PARAMS)
        if ring is None:
            ring = torch.zeros(1, 2, device=device)
        return cls(term_ids=ids, weights=weights, params=params, ring=ring.to(torch.float32).contiguous())

    def accumulate(self, env: Any, sums: torch.Tensor) -> None:
        """``sums (K, N) += weighted terms`` of ``env``'s current substep state (no host sync; capturable)."""
        if self._views is None or self._views[0] is not env:
            q = env.terrain
            tensors = (self.term_ids, self.weights, self.params, self.ring)
            tensors += (env.commands, env.base_lin_vel_b, env.base_ang_vel_b, env.projected_gravity)
            tensors += (env.joint_vel, env.joint_torque, env.actions, env.prev_actions, env.prev_prev_actions)
            tensors += (env.foot_pos_w, env.foot_vel_w, env.foot_contact, env.stance_time)
            tensors += (env.undesired_contact,)
            device = wp.get_device(str(sums.device))  # (initialises warp)
            grid = SteppableGrid()
            grid.cells = wp.from_torch(q.steppable_cells)
            grid.nx, grid.ny, grid.res = q.nx, q.ny, q.resolution
            grid.ox, grid.oy = q.origin
            views = [wp.from_torch(t) for t in tensors] + [grid]
            self._views = (env, device, views, sums, wp.from_torch(sums))
        _, device, views, held, out = self._views
        if held is not sums:
            raise ValueError("FusedRewardTerms.accumulate: sums must be the buffer of the first call")
        wp.launch(
            accumulate_kernel,
            dim=sums.shape[1],
            inputs=views,
            outputs=[out],
            device=device,
            stream=warp_stream(sums.device),
        )
