"""Observation assembly (docs/architecture.md, "Observation layout") and the named NaN check.

Proprioception ``p (N, 48)``, in this order::

    projected_gravity (3), base_ang_vel_b (3) [rad/s], base_lin_vel_b (3) [m/s], joint_pos - q_nom (12) [rad],
    joint_vel (12) [rad/s], previous q_des - q_nom (12) [rad], command (v_x, v_y, omega_z) (3)

Each group is ``cat([p, M.reshape(N, -1)], -1)`` of size ``48 + H*W*3``; ``"policy"`` carries the noisy
quantities, ``"critic"`` the clean ones.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDict

from deltaloco.obs_layout import PROPRIO_TERMS


def term_slices(num_cells: int) -> list[tuple[str, slice]]:
    """(name, slice) of every term of a flattened observation with ``num_cells = H*W`` map cells."""
    out, start = [], 0
    for name, n in (*PROPRIO_TERMS, ("elevation_map", 3 * num_cells)):
        out.append((name, slice(start, start + n)))
        start += n
    return out


def proprioception(
    *,
    projected_gravity: torch.Tensor,
    base_ang_vel_b: torch.Tensor,
    base_lin_vel_b: torch.Tensor,
    joint_pos: torch.Tensor,
    q_nom: torch.Tensor,
    joint_vel: torch.Tensor,
    prev_q_des: torch.Tensor,
    command: torch.Tensor,
) -> torch.Tensor:
    """The 48 proprioceptive values ``(N, 48)``; joint tensors ``(N, 12)``, ``q_nom (12,)``, others ``(N, 3)``."""
    return torch.cat(
        [
            projected_gravity,
            base_ang_vel_b,
            base_lin_vel_b,
            joint_pos - q_nom,
            joint_vel,
            prev_q_des - q_nom,
            command,
        ],
        dim=-1,
    )


class ProprioNoise:
    """Uniform noise ``U(-s, s)`` per proprioceptive term for the actor; ``s`` per term in SI units.

    Args:
        scales: term name (see ``PROPRIO_TERMS``) -> half-width ``s`` (>= 0) in the term's unit. Terms not
            named get no noise.
        device: torch device.
    """

    def __init__(self, *, scales: Mapping[str, float], device: torch.device | str = "cpu") -> None:
        names = [n for n, _ in PROPRIO_TERMS]
        unknown = sorted(set(scales) - set(names))
        if unknown:
            raise ValueError(f"unknown proprioception noise term(s) {unknown}; valid terms: {names}")
        parts = []
        for name, n in PROPRIO_TERMS:
            s = float(scales.get(name, 0.0))
            if s < 0.0:
                raise ValueError(f"proprioception noise scale of {name} must be >= 0, got {s}")
            parts.append(torch.full((n,), s))
        self.scale = torch.cat(parts).to(device)
        self.enabled = bool((self.scale > 0).any())

    def __call__(self, p: torch.Tensor) -> torch.Tensor:
        """Noisy copy of ``p (N, 48)``."""
        if not self.enabled:
            return p
        return p + (2.0 * torch.rand_like(p) - 1.0) * self.scale


def build_observations(
    p_policy: torch.Tensor, map_policy: torch.Tensor, p_critic: torch.Tensor, map_critic: torch.Tensor
) -> TensorDict:
    """TensorDict with ``"policy"`` and ``"critic"``, each ``(N, 48 + H*W*3)``; maps are ``(N, H, W, 3)``."""
    n = p_policy.shape[0]
    return TensorDict(
        {
            "policy": torch.cat([p_policy, map_policy.reshape(n, -1)], dim=-1),
            "critic": torch.cat([p_critic, map_critic.reshape(n, -1)], dim=-1),
        },
        batch_size=[n],
        device=p_policy.device,
    )


class NonFiniteObservationError(ValueError):
    """An observation (or reward) contains NaN or inf; the message names the group, env index and term."""


def check_finite(obs: TensorDict, num_cells: int, rewards: torch.Tensor | None = None) -> None:
    """Raise :class:`NonFiniteObservationError` naming the first bad (group, env, term), or the first env
    whose ``rewards (N,)`` are not finite; one host sync when every value is finite (the usual case), more
    only to name the culprit."""
    groups = list(obs.items())
    tensors = [x for _, x in groups] + ([] if rewards is None else [rewards])
    if bool(torch.stack([torch.isfinite(x).all() for x in tensors]).all()):
        return
    slices = term_slices(num_cells)
    for group, x in groups:
        bad = ~torch.isfinite(x)
        if not bool(bad.any()):
            continue
        env, col = (int(v) for v in bad.nonzero()[0])
        term = next(name for name, sl in slices if sl.start <= col < sl.stop)
        n_bad = int(bad.any(dim=-1).sum())
        raise NonFiniteObservationError(
            f"observation group '{group}' is not finite (NaN/inf) in env {env}, term '{term}' "
            f"(column {col}); {n_bad} env(s) affected"
        )
    bad = ~torch.isfinite(rewards)
    raise NonFiniteObservationError(
        f"reward is not finite (NaN/inf) in env {int(bad.nonzero()[0, 0])}; {int(bad.sum())} env(s) affected "
        "(the observations are finite: a reward term's arithmetic, env.rewards)"
    )
