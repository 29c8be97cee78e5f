"""Observation noise of the actor's elevation map, modelled on how a real elevation mapper errs.

All parameters are SI: metres, seconds, probabilities per cell per policy step.

- ``height_std`` [m]: i.i.d. Gaussian noise on every cell height, redrawn every step (sensor noise).
- ``offset_xy_std`` / ``offset_z_std`` [m]: per-episode constant map offset (localisation and
  calibration error), drawn at reset from a zero-mean Gaussian. The xy offset shifts *where* the
  terrain is measured (cell ``(i, j)`` reports the height at its world xy plus the offset) while the
  cell keeps its nominal position, exactly as a mis-localised map does; the z offset is added to every
  height.
- ``drift_xy_rate`` / ``drift_z_rate`` [m/sqrt(s)]: a random walk added on top of the offset (odometry
  drift), ``d <- clamp(d + rate * sqrt(dt) * N(0, 1), -drift_max, drift_max)``, restarted at zero at reset;
  ``drift_xy_max`` / ``drift_z_max`` [m] bound it.
- ``spike_prob`` [1/cell/step] and ``spike_height`` [m]: outliers (reflections, legs seen by the
  sensor); a spiking cell gets ``+-U(0.5, 1) * spike_height`` added.
- ``missing_prob`` [1/cell/step]: cells with no measurement. A real mapper leaves them NaN; we mark
  them NaN and then fill them the way a mapper's in-painting does: with the mean of the valid cells of
  their 3 x 3 neighbourhood, or, when none of those is valid, with the mean of all valid cells of that
  environment's map (0 m if the whole map is missing, which has probability ``missing_prob ** (H W)``).

Everything is vectorised over environments and cells and sync-free (``torch.where`` on masks), so it
can run inside a captured CUDA graph.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F


class MapNoise:
    """Per-environment noise state and the noisy-map transform.

    Args:
        num_envs: N.
        device: torch device of the state.
        height_std, offset_xy_std, offset_z_std, drift_xy_rate, drift_z_rate, drift_xy_max, drift_z_max,
        spike_height: see the module docstring (all >= 0).
        spike_prob, missing_prob: probabilities in [0, 1].
    """

    def __init__(
        self,
        *,
        num_envs: int,
        device: torch.device | str = "cpu",
        height_std: float = 0.0,
        offset_xy_std: float = 0.0,
        offset_z_std: float = 0.0,
        drift_xy_rate: float = 0.0,
        drift_z_rate: float = 0.0,
        drift_xy_max: float = 0.0,
        drift_z_max: float = 0.0,
        spike_prob: float = 0.0,
        spike_height: float = 0.0,
        missing_prob: float = 0.0,
    ) -> None:
        nonneg = dict(
            height_std=height_std,
            offset_xy_std=offset_xy_std,
            offset_z_std=offset_z_std,
            drift_xy_rate=drift_xy_rate,
            drift_z_rate=drift_z_rate,
            drift_xy_max=drift_xy_max,
            drift_z_max=drift_z_max,
            spike_height=spike_height,
        )
        for name, value in nonneg.items():
            if value < 0.0:
                raise ValueError(f"map noise {name} must be >= 0, got {value}")
        for name, value in dict(spike_prob=spike_prob, missing_prob=missing_prob).items():
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"map noise {name} must be a probability in [0, 1], got {value}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.device = torch.device(device)
        self.height_std = float(height_std)
        self.offset_xy_std, self.offset_z_std = float(offset_xy_std), float(offset_z_std)
        self.drift_xy_rate, self.drift_z_rate = float(drift_xy_rate), float(drift_z_rate)
        self.drift_xy_max, self.drift_z_max = float(drift_xy_max), float(drift_z_max)
        self.spike_prob, self.spike_height = float(spike_prob), float(spike_height)
        self.missing_prob = float(missing_prob)
        n = self.num_envs
        self.offset_xy = torch.zeros(n, 2, device=self.device)
        self.offset_z = torch.zeros(n, device=self.device)
        self.drift_xy = torch.zeros(n, 2, device=self.device)
        self.drift_z = torch.zeros(n, device=self.device)

    def reset(self, mask: torch.Tensor) -> None:
        """Redraw the per-episode offsets and zero the drift of the envs where ``mask (N,) bool`` is set."""
        n = self.num_envs
        m1 = mask[:, None]
        new_xy = torch.randn(n, 2, device=self.device) * self.offset_xy_std
        new_z = torch.randn(n, device=self.device) * self.offset_z_std
        self.offset_xy.copy_(torch.where(m1, new_xy, self.offset_xy))
        self.offset_z.copy_(torch.where(mask, new_z, self.offset_z))
        self.drift_xy.masked_fill_(m1, 0.0)
        self.drift_z.masked_fill_(mask, 0.0)

    def advance(self, dt: float) -> None:
        """One random-walk step of the drift over ``dt`` [s]."""
        sq = math.sqrt(dt)
        step_xy = torch.randn_like(self.drift_xy) * (self.drift_xy_rate * sq)
        step_z = torch.randn_like(self.drift_z) * (self.drift_z_rate * sq)
        self.drift_xy.copy_((self.drift_xy + step_xy).clamp(-self.drift_xy_max, self.drift_xy_max))
        self.drift_z.copy_((self.drift_z + step_z).clamp(-self.drift_z_max, self.drift_z_max))

    def shift_query(self, xy_w: torch.Tensor) -> torch.Tensor:
        """Where the noisy map measures: ``xy_w (N, H, W, 2)`` + offset + drift [m, world]."""
        return xy_w + (self.offset_xy + self.drift_xy)[:, None, None, :]

    def perturb_heights(self, heights: torch.Tensor) -> torch.Tensor:
        """Noisy heights ``(N, H, W)`` [m] from the heights measured at ``shift_query`` positions."""
        h = heights + (self.offset_z + self.drift_z)[:, None, None]
        if self.height_std > 0.0:
            h = h + torch.randn_like(h) * self.height_std
        if self.spike_prob > 0.0:
            spike = torch.rand_like(h) < self.spike_prob
            sign = torch.where(torch.rand_like(h) < 0.5, -1.0, 1.0)
            mag = (0.5 + 0.5 * torch.rand_like(h)) * self.spike_height
            h = torch.where(spike, h + sign * mag, h)
        if self.missing_prob > 0.0:
            missing = torch.rand_like(h) < self.missing_prob
            h = fill_missing(torch.where(missing, torch.full_like(h, float("nan")), h))
        return h


def fill_missing(heights: torch.Tensor) -> torch.Tensor:
    """Fill NaN cells of ``heights (N, H, W)`` [m]: 3 x 3 valid-neighbour mean, else the map's valid mean."""
    valid = ~torch.isnan(heights)
    vals = torch.where(valid, heights, torch.zeros_like(heights)).unsqueeze(1)
    w = valid.to(heights.dtype).unsqueeze(1)
    # Sums (not averages) over the 3x3 window: avg_pool with count_include_pad=True divides by 9 everywhere.
    nb_sum = F.avg_pool2d(vals, 3, stride=1, padding=1, count_include_pad=True).squeeze(1) * 9.0
    nb_cnt = F.avg_pool2d(w, 3, stride=1, padding=1, count_include_pad=True).squeeze(1) * 9.0
    env_sum = vals.sum(dim=(1, 2, 3))
    env_cnt = w.sum(dim=(1, 2, 3))
    env_mean = (env_sum / env_cnt.clamp_min(1.0))[:, None, None]
    nb_mean = nb_sum / nb_cnt.clamp_min(1.0)
    fill = torch.where(nb_cnt > 0.5, nb_mean, env_mean.expand_as(nb_mean))
    return torch.where(valid, heights, fill)


def sample_noisy_map(
    sampler, noise: MapNoise, height_fn, base_pos: torch.Tensor, base_quat: torch.Tensor
) -> torch.Tensor:
    """The actor's map ``(N, H, W, 3)`` [m, base frame]: measured at shifted positions, noisy heights.

    ``sampler`` is a :class:`deltaloco.maps.elevation.ElevationMapSampler`; cells keep their nominal
    positions (the map does not know it is mis-localised), only their heights are wrong.
    """
    xy_w = sampler.query_xy(base_pos, base_quat)
    heights = noise.perturb_heights(height_fn(noise.shift_query(xy_w)))
    return sampler.to_base_frame(xy_w, heights, base_pos, base_quat)
