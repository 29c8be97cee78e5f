"""Velocity commands ``(v_x [m/s], v_y [m/s], omega_z [rad/s])`` in the base (heading) frame.

A command is drawn per environment at the start of each episode and held for the whole episode.
Training and evaluation differ only by their ranges: the paper's stage-10 protocol is
``v_x = 1.0 m/s, v_y = 0, omega_z ~ U(-0.5, 0.5) rad/s`` (see ``conf/env/default.yaml: eval_commands``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

_NAMES = ("lin_vel_x", "lin_vel_y", "ang_vel_z")


def _as_range(name: str, value: Sequence[float]) -> tuple[float, float]:
    lo, hi = (float(v) for v in value)
    if lo > hi:
        raise ValueError(f"command range {name} must be [low, high] with low <= high, got {list(value)}")
    return lo, hi


class CommandSampler:
    """Uniform per-episode commands for ``num_envs`` environments.

    Args:
        num_envs: N.
        lin_vel_x: ``[low, high]`` of v_x [m/s].
        lin_vel_y: ``[low, high]`` of v_y [m/s].
        ang_vel_z: ``[low, high]`` of omega_z [rad/s].
        device: torch device.

    ``commands`` is the ``(N, 3)`` buffer read by observations and rewards; it is updated in place.
    """

    def __init__(
        self,
        *,
        num_envs: int,
        lin_vel_x: Sequence[float],
        lin_vel_y: Sequence[float],
        ang_vel_z: Sequence[float],
        device: torch.device | str = "cpu",
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        ranges = [_as_range(n, v) for n, v in zip(_NAMES, (lin_vel_x, lin_vel_y, ang_vel_z))]
        self.device = torch.device(device)
        self.num_envs = int(num_envs)
        self.low = torch.tensor([r[0] for r in ranges], device=self.device)
        self.high = torch.tensor([r[1] for r in ranges], device=self.device)
        self.commands = torch.zeros(self.num_envs, 3, device=self.device)

    def set_ranges(
        self, *, lin_vel_x: Sequence[float], lin_vel_y: Sequence[float], ang_vel_z: Sequence[float]
    ) -> None:
        """Switch the distribution in place (e.g. training -> evaluation); the buffers keep their storage."""
        ranges = [_as_range(n, v) for n, v in zip(_NAMES, (lin_vel_x, lin_vel_y, ang_vel_z))]
        self.low.copy_(torch.tensor([r[0] for r in ranges]))
        self.high.copy_(torch.tensor([r[1] for r in ranges]))

    def resample(self, mask: torch.Tensor) -> None:
        """Draw new commands for the envs where ``mask (N,) bool`` is set; sync-free."""
        new = self.low + (self.high - self.low) * torch.rand(self.num_envs, 3, device=self.device)
        self.commands.copy_(torch.where(mask[:, None], new, self.commands))
