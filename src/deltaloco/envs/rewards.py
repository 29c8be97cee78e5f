"""Reward terms and their positive--negative composition (RAIBO2-style, adapted for sparse terrain).

Every term is a pure vectorised function ``term(env, **params) -> Tensor (N,)`` of the environment
state below. Positive terms are rewards (tracking), negative terms are *costs* ``>= 0`` that enter with
a negative weight. Per policy step, each weighted term is averaged over the physics substeps, then

    r = r_pos * exp(negative_scale * r_neg) + failure_penalty * failed,

with ``r_pos`` the sum of the positive weighted terms, ``r_neg <= 0`` the sum of the negative ones,
``negative_scale = 0.1`` and ``failure_penalty = -50`` (paper, Sec. "Policy Learning, Reward, and
Curriculum"). Terms are chosen in ``conf/reward/*.yaml`` by ``_target_`` (one entry per term:
``_target_``, ``weight``, ``params``).

State read from ``env`` (all torch, world frame ``_w``, base frame ``_b``, SI units):
``commands (N, 3)``, ``base_lin_vel_b (N, 3)``, ``base_ang_vel_b (N, 3)``, ``projected_gravity (N, 3)``,
``joint_vel (N, 12)``, ``joint_torque (N, 12)``, ``actions / prev_actions / prev_prev_actions (N, 12)``,
``foot_pos_w (N, 4, 3)``, ``foot_vel_w (N, 4, 3)``, ``foot_contact (N, 4) bool``, ``stance_time (N, 4)`` [s],
``undesired_contact (N, B) bool`` (base, thighs, shanks), ``terrain`` (``steppable(xy) -> bool``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from functools import partial
from typing import Any

import torch
from hydra.utils import get_method

# --- positive terms ---------------------------------------------------------------------------------


def lin_vel_tracking(env: Any, *, sigma: float) -> torch.Tensor:
    """``exp(-|v_cmd_xy - v_b_xy|^2 / sigma)``; ``sigma`` [m^2/s^2]."""
    err = (env.commands[:, :2] - env.base_lin_vel_b[:, :2]).square().sum(-1)
    return torch.exp(-err / sigma)


def ang_vel_tracking(env: Any, *, sigma: float) -> torch.Tensor:
    """``exp(-(omega_cmd - omega_z)^2 / sigma)``; ``sigma`` [rad^2/s^2]."""
    err = (env.commands[:, 2] - env.base_ang_vel_b[:, 2]).square()
    return torch.exp(-err / sigma)


# --- negative terms (costs >= 0) --------------------------------------------------------------------


def torque(env: Any) -> torch.Tensor:
    """``sum tau^2`` [N^2 m^2]."""
    return env.joint_torque.square().sum(-1)


def joint_speed(env: Any) -> torch.Tensor:
    """``sum qdot^2`` [rad^2/s^2]."""
    return env.joint_vel.square().sum(-1)


def action_smoothness(env: Any, *, second_order: float = 1.0) -> torch.Tensor:
    """First- plus ``second_order`` x second-order differences of the actions (dimensionless)."""
    d1 = (env.actions - env.prev_actions).square().sum(-1)
    d2 = (env.actions - 2.0 * env.prev_actions + env.prev_prev_actions).square().sum(-1)
    return d1 + second_order * d2


def orientation(env: Any, *, tolerance: float = 0.0) -> torch.Tensor:
    """Tilt beyond ``tolerance`` [rad], squared: relaxed posture regularisation for rough terrain."""
    tilt = torch.acos((-env.projected_gravity[:, 2]).clamp(-1.0, 1.0))
    return torch.relu(tilt - tolerance).square()


def base_motion(env: Any, *, roll_pitch_rate: float = 0.5) -> torch.Tensor:
    """``v_z^2 + roll_pitch_rate * (omega_x^2 + omega_y^2)`` in the base frame."""
    return env.base_lin_vel_b[:, 2].square() + roll_pitch_rate * env.base_ang_vel_b[:, :2].square().sum(-1)


def foot_slip(env: Any) -> torch.Tensor:
    """``sum_feet contact * |v_foot_xy|^2`` [m^2/s^2]."""
    return (env.foot_contact.float() * env.foot_vel_w[..., :2].square().sum(-1)).sum(-1)


def prolonged_stance(env: Any, *, threshold: float, min_command: float = 0.1) -> torch.Tensor:
    """``sum_feet relu(stance_time - threshold)`` [s], only while the command asks for motion.

    ``min_command`` compares ``|v_cmd_xy| + |omega_cmd|`` (m/s and rad/s summed as numbers).
    """
    moving = (env.commands[:, :2].norm(dim=-1) + env.commands[:, 2].abs()) > min_command
    return torch.relu(env.stance_time - threshold).sum(-1) * moving.float()


def undesired_contacts(env: Any) -> torch.Tensor:
    """Number of base, thigh and shank bodies touching anything."""
    return env.undesired_contact.float().sum(-1)


def _ring(radius: float, num_points: int, device: torch.device) -> torch.Tensor:
    ang = torch.arange(num_points, device=device) * (2.0 * math.pi / num_points)
    return radius * torch.stack([torch.cos(ang), torch.sin(ang)], dim=-1)


def foot_edge(env: Any, *, radius: float, num_points: int = 8) -> torch.Tensor:
    """Feet in contact near a non-steppable cell: per foot, the fraction of ``num_points`` points on a
    circle of ``radius`` [m] around the foot that are not steppable, summed over the feet."""
    ring = _ring(radius, num_points, env.foot_pos_w.device)
    pts = env.foot_pos_w[..., None, :2] + ring  # (N, 4, P, 2)
    off = (~env.terrain.steppable(pts)).float().mean(-1)
    return (off * env.foot_contact.float()).sum(-1)


def foot_in_gap(env: Any) -> torch.Tensor:
    """Number of feet in contact whose own position is over a non-steppable cell (gap floor, edge wall)."""
    off = ~env.terrain.steppable(env.foot_pos_w[..., :2])
    return (off & env.foot_contact).float().sum(-1)


# --- composition -------------------------------------------------------------------------------------


def _build_terms(entries: Mapping[str, Mapping[str, Any]], sign: int) -> list[tuple[str, float, Callable]]:
    terms = []
    for name, entry in entries.items():
        keys = set(entry)
        if not {"_target_", "weight"} <= keys or not keys <= {"_target_", "weight", "params"}:
            raise ValueError(
                f"reward term '{name}' must have keys _target_, weight and optionally params; got {sorted(keys)}"
            )
        weight = float(entry["weight"])
        if weight * sign < 0:
            kind = "positive" if sign > 0 else "negative"
            raise ValueError(f"reward term '{name}' is {kind} and needs a weight of that sign, got {weight}")
        fn = get_method(str(entry["_target_"]))
        params = dict(entry.get("params") or {})
        terms.append((name, weight, partial(fn, **params)))
    return terms


class RewardManager:
    """Accumulates the weighted terms over substeps and composes the policy-step reward.

    Args:
        positive: name -> ``{_target_, weight >= 0, params}``.
        negative: name -> ``{_target_, weight <= 0, params}``.
        negative_scale: factor inside ``exp`` (paper: 0.1).
        failure_penalty: added on failure (paper: -50).
        num_envs: N.
        device: torch device.
        fused: accumulate the terms with one warp launch per substep
            (:class:`~deltaloco.envs.reward_kernels.FusedRewardTerms`) where every term has a kernel
            counterpart; the torch terms otherwise, and always when False. Same terms, float32 rounding
            aside (``env.fused_kernels``).
    """

    def __init__(
        self,
        *,
        positive: Mapping[str, Mapping[str, Any]],
        negative: Mapping[str, Mapping[str, Any]],
        negative_scale: float = 0.1,
        failure_penalty: float = -50.0,
        num_envs: int,
        device: torch.device | str = "cpu",
        fused: bool = False,
    ) -> None:
        self.positive = _build_terms(positive, +1)
        self.negative = _build_terms(negative, -1)
        if not self.positive:
            raise ValueError("the reward needs at least one positive term (r = r_pos * exp(...) would be 0)")
        self.names = [n for n, _, _ in self.positive] + [n for n, _, _ in self.negative]
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"reward term names must be unique across positive and negative: {self.names}")
        self.negative_scale = float(negative_scale)
        self.failure_penalty = float(failure_penalty)
        self.device = torch.device(device)
        self.num_pos = len(self.positive)
        self._sums = torch.zeros(len(self.names), num_envs, device=self.device)
        self._count = torch.zeros((), device=self.device)
        self.terms = torch.zeros(len(self.names), num_envs, device=self.device)
        """Last policy step's substep-averaged weighted terms ``(K, N)``, rows in ``names`` order."""
        self.log_names = [f"Reward/{n}" for n in self.names]
        self.log_names += ["Reward/positive_sum", "Reward/negative_sum", "Reward/total"]
        self.log_values = torch.zeros(len(self.log_names), device=self.device)
        """Env-mean of each weighted term, of r_pos, r_neg and r, for the last policy step; static storage."""
        self.fused = None
        """The warp accumulation in use (None: the torch terms)."""
        if fused:
            from deltaloco.envs.reward_kernels import FusedRewardTerms

            self.fused = FusedRewardTerms.of(self.positive + self.negative, self.device)

    def accumulate(self, env: Any) -> None:
        """Add the weighted terms of the current substep state."""
        if self.fused is not None:
            self.fused.accumulate(env, self._sums)
        else:
            vals = [w * fn(env) for _, w, fn in self.positive] + [w * fn(env) for _, w, fn in self.negative]
            self._sums.add_(torch.stack(vals))
        self._count.add_(1.0)

    def compute(self, failed: torch.Tensor) -> torch.Tensor:
        """Policy-step reward ``(N,)`` from the accumulated substeps; ``failed (N,) bool``. Clears the sums."""
        self.terms.copy_(self._sums / self._count.clamp_min(1.0))
        reward = compose(self.terms[: self.num_pos], self.terms[self.num_pos :], self.negative_scale)
        reward = reward + self.failure_penalty * failed.float()
        self.log_values[:-3].copy_(self.terms.mean(-1))
        self.log_values[-3].copy_(self.terms[: self.num_pos].sum(0).mean())
        self.log_values[-2].copy_(self.terms[self.num_pos :].sum(0).mean())
        self.log_values[-1].copy_(reward.mean())
        self._sums.zero_()
        self._count.zero_()
        return reward


def compose(pos: torch.Tensor, neg: torch.Tensor, negative_scale: float) -> torch.Tensor:
    """``sum(pos) * exp(negative_scale * sum(neg))`` over the term axis 0: ``(Kp, N), (Kn, N) -> (N,)``."""
    return pos.sum(0) * torch.exp(negative_scale * neg.sum(0))
