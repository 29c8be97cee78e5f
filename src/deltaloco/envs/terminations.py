"""Episode terminations: failures (penalised, not bootstrapped) versus the 4.0 s time-out (bootstrapped).

Each failure condition is a pure function ``cond(env, **params) -> Tensor (N,) bool`` chosen by
``_target_`` in ``conf/env/*.yaml: terminations`` (entries ``{_target_, params}``). The state read from
``env``: ``base_pos_w (N, 3)``, ``projected_gravity (N, 3)``, ``failure_contact (N, B) bool`` (base and thigh
bodies touched anything during the policy step), ``terrain`` (``height(xy)``), ``base_lin_vel_w (N, 3)``,
``base_ang_vel_b (N, 3)``, ``joint_pos``/``joint_vel (N, 12)``, ``q_nom (12,)``, ``episode_length_buf (N,)``,
``max_episode_length``, ``tile_index (N,)`` and ``tile_field_lo``/``tile_field_hi (T, 2)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from functools import partial
from typing import Any

import torch
from hydra.utils import get_method


def base_or_thigh_contact(env: Any) -> torch.Tensor:
    """Any base or thigh contact during the policy step."""
    return env.failure_contact.any(-1)


def fell_into_gap(env: Any, *, radius: float, margin: float, num_points: int = 8) -> torch.Tensor:
    """Base below the top of the terrain around it: ``base_z < max(h on a ring of radius) - margin``.

    The surface the robot stands on is taken as the highest terrain at the base and on ``num_points``
    points of a circle of ``radius`` [m] around it; a base that sank ``margin`` [m] below it has dropped
    into a gap or pit (pits lie ``pit_depth`` below the surface, far below any walking height).
    """
    base = env.base_pos_w
    ang = torch.arange(num_points, device=base.device) * (2.0 * math.pi / num_points)
    ring = radius * torch.stack([torch.cos(ang), torch.sin(ang)], dim=-1)
    ring = torch.cat([torch.zeros(1, 2, device=base.device), ring], dim=0)  # (P + 1, 2)
    top = env.terrain.height(base[:, None, :2] + ring).amax(dim=-1)
    return base[:, 2] < top - margin


def base_too_low(env: Any, *, min_height: float) -> torch.Tensor:
    """Base closer than ``min_height`` [m] to the terrain directly below it."""
    h = env.terrain.height(env.base_pos_w[:, :2])
    return env.base_pos_w[:, 2] - h < min_height


def bad_orientation(env: Any, *, max_tilt: float) -> torch.Tensor:
    """Tilt of the base z axis from the world vertical beyond ``max_tilt`` [rad]."""
    return -env.projected_gravity[:, 2] < math.cos(max_tilt)


def implausible_state(
    env: Any, *, max_lin_vel: float, max_ang_vel: float, max_joint_vel: float, max_joint_offset: float
) -> torch.Tensor:
    """Solver blow-up guard: base speed beyond ``max_lin_vel`` [m/s], base angular speed beyond
    ``max_ang_vel`` [rad/s], a joint faster than ``max_joint_vel`` [rad/s] or further than
    ``max_joint_offset`` [rad] from its nominal angle, or a non-finite one of these. Limits far above what
    the robot can do: only a state the solver threw away trips it. The episode ends in the same step, so
    the state never reaches the policy or rsl-rl's running observation normaliser, whose variance a single
    such sample inflates by orders of magnitude for the rest of the run."""
    lin = torch.linalg.vector_norm(env.base_lin_vel_w, dim=-1)
    ang = torch.linalg.vector_norm(env.base_ang_vel_b, dim=-1)
    jv = env.joint_vel.abs().amax(dim=-1)
    jp = (env.joint_pos - env.q_nom).abs().amax(dim=-1)
    bad = (lin > max_lin_vel) | (ang > max_ang_vel) | (jv > max_joint_vel) | (jp > max_joint_offset)
    return bad | ~torch.isfinite(lin + ang + jv + jp)


def left_field(env: Any, *, margin: float = 0.0) -> torch.Tensor:
    """Base more than ``margin`` [m] outside the field of its tile (``tile_field_lo/hi (T, 2)`` by
    ``tile_index (N,)``: the terrain of the tile's stage around it, or an evaluation field), so what a
    robot meets off its tile is terrain of its stage or this failure (docs/terrain.md "Fields")."""
    xy = env.base_pos_w[:, :2]
    t = env.tile_index
    return ((xy < env.tile_field_lo[t] - margin) | (xy > env.tile_field_hi[t] + margin)).any(-1)


def time_out(env: Any) -> torch.Tensor:
    """Episode reached ``max_episode_length`` policy steps."""
    return env.episode_length_buf >= env.max_episode_length


class TerminationManager:
    """OR of the failure conditions, plus the time-out.

    Args:
        failures: name -> ``{_target_, params}`` of failure conditions.
        num_envs: N.
        device: torch device.

    ``compute(env)`` returns ``(failed, timed_out)`` bools ``(N,)``; ``timed_out`` excludes failures so a
    failing last step is not bootstrapped. Per-condition flags of the last call are in ``flags (C, N)``.
    """

    def __init__(
        self, *, failures: Mapping[str, Mapping[str, Any]], num_envs: int, device: torch.device | str = "cpu"
    ) -> None:
        self.conditions: list[tuple[str, Callable]] = []
        for name, entry in failures.items():
            keys = set(entry)
            if "_target_" not in keys or not keys <= {"_target_", "params"}:
                raise ValueError(
                    f"termination '{name}' must have keys _target_ and optionally params; got {sorted(keys)}"
                )
            fn = get_method(str(entry["_target_"]))
            self.conditions.append((name, partial(fn, **dict(entry.get("params") or {}))))
        self.names = [n for n, _ in self.conditions]
        self.flags = torch.zeros(len(self.conditions), num_envs, dtype=torch.bool, device=device)
        self.log_names = [f"Termination/{n}" for n in self.names] + ["Termination/time_out"]
        self.log_values = torch.zeros(len(self.log_names), device=device)

    def compute(self, env: Any) -> tuple[torch.Tensor, torch.Tensor]:
        if self.conditions:
            self.flags.copy_(torch.stack([fn(env) for _, fn in self.conditions]))
        failed = self.flags.any(0)
        timed_out = time_out(env) & ~failed
        self.log_values[:-1].copy_(self.flags.float().mean(-1))
        self.log_values[-1].copy_(timed_out.float().mean())
        return failed, timed_out
