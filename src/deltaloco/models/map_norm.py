"""The paper's elevation-map normalisation, in exactly one place.

Before entering the policy the base-frame coordinates of every map cell are normalised as
``x~ = x / 1.25``, ``y~ = y / 0.75``, ``z~ = clamp(z, -0.8, 0.8) / 0.6`` (DELTA paper, Method/Overview).
Every encoder calls :func:`normalize_map` on the raw map it receives; nothing else rescales map values.
"""

from __future__ import annotations

import torch

X_SCALE = 1.25
"""[m] divisor of the base-frame x coordinate."""
Y_SCALE = 0.75
"""[m] divisor of the base-frame y coordinate."""
Z_CLAMP = 0.8
"""[m] the base-frame z coordinate is clamped to ``[-Z_CLAMP, Z_CLAMP]`` before scaling."""
Z_SCALE = 0.6
"""[m] divisor of the clamped z coordinate."""


def normalize_xyz(xyz: torch.Tensor) -> torch.Tensor:
    """Normalise base-frame points ``(..., 3)`` [m] -> ``(..., 3)`` [dimensionless]."""
    x = xyz[..., 0] / X_SCALE
    y = xyz[..., 1] / Y_SCALE
    z = xyz[..., 2].clamp(-Z_CLAMP, Z_CLAMP) / Z_SCALE
    return torch.stack((x, y, z), dim=-1)


def normalize_map(elevation_map: torch.Tensor) -> torch.Tensor:
    """Normalise an elevation map ``(B, H, W, 3)`` of base-frame (x, y, z) [m]; same shape out."""
    return normalize_xyz(elevation_map)
