"""Bilinear sampling of the robot-centred elevation map at metric base-frame locations.

The map ``(B, H, W, C)`` is a regular grid: row ``i`` at ``x_i = -Lx/2 + i * Lx/(H-1)``, column ``j`` at
``y_j = -Ly/2 + j * Ly/(W-1)`` (docs/architecture.md). A location ``(x, y)`` [m] is therefore the
fractional index ``(x + Lx/2) * (H-1)/Lx`` along rows and ``(y + Ly/2) * (W-1)/Ly`` along columns, which
is exactly ``grid_sample``'s ``align_corners=True`` convention with normalised coordinates
``(y / (Ly/2), x / (Lx/2))`` (grid_sample's first coordinate indexes the width axis). Locations outside
the map are clamped to its border (``padding_mode="border"``); DELTA never asks for one, its bounded
locations keep every patch inside.

Two implementations, equal to rounding: :func:`sample_points` (``torch.nn.functional.grid_sample``; fast,
differentiable in the locations, ONNX-exportable from opset 16) and :func:`sample_points_reference`
(explicit floor / gather / lerp in plain PyTorch), used to test the fast one.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def patch_offsets(size: int, step: float, *, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Offsets [m] of a ``size x size`` patch with spacing ``step`` [m], centred on 0.

    Returns ``(size*size, 2)`` as (dx, dy), row-major: entry ``a*size + b`` is
    ``((a - (size-1)/2) * step, (b - (size-1)/2) * step)``, so rows run along base x like the map's.
    """
    if isinstance(size, bool) or not isinstance(size, int) or size < 1 or size % 2 == 0:
        raise ValueError(f"patch size must be an odd positive int (valid values: 1, 3, 5, ...), got {size!r}")
    if not step > 0:
        raise ValueError(f"patch step must be a positive length in metres, got {step!r}")
    ticks = (torch.arange(size, dtype=torch.float64) - (size - 1) / 2) * step
    dx, dy = torch.meshgrid(ticks, ticks, indexing="ij")
    return torch.stack((dx.reshape(-1), dy.reshape(-1)), dim=-1).to(dtype)


def channels_first(elevation_map: torch.Tensor) -> torch.Tensor:
    """``(B, H, W, C)`` -> contiguous ``(B, C, H, W)``, the layout :func:`sample_points_cf` reads.

    Encoders convert once per forward pass and sample many times from the result."""
    return elevation_map.permute(0, 3, 1, 2).contiguous()


def sample_points_cf(
    map_cf: torch.Tensor, xy: torch.Tensor, length_x: float, length_y: float
) -> torch.Tensor:
    """Bilinear samples of a channels-first map ``(B, C, H, W)`` at ``xy (B, N, M, 2)`` [m, base frame].

    Returns ``(B, N, M, C)``."""
    return _grid_sample(map_cf, xy, length_x, length_y).permute(0, 2, 3, 1)


def _grid_sample(map_cf: torch.Tensor, xy: torch.Tensor, length_x: float, length_y: float) -> torch.Tensor:
    """``grid_sample`` of ``map_cf (B, C, H, W)`` at ``xy (B, N, M, 2)`` [m] -> ``(B, C, N, M)``."""
    grid = torch.stack((xy[..., 1] * (2.0 / length_y), xy[..., 0] * (2.0 / length_x)), dim=-1)
    return F.grid_sample(map_cf, grid, mode="bilinear", padding_mode="border", align_corners=True)


def sample_points(
    elevation_map: torch.Tensor, xy: torch.Tensor, length_x: float, length_y: float
) -> torch.Tensor:
    """Bilinear samples of ``elevation_map (B, H, W, C)`` at ``xy (B, N, M, 2)`` [m]; ``(B, N, M, C)``."""
    return sample_points_cf(channels_first(elevation_map), xy, length_x, length_y)


def sample_points_reference(
    elevation_map: torch.Tensor, xy: torch.Tensor, length_x: float, length_y: float
) -> torch.Tensor:
    """Plain-PyTorch reference of :func:`sample_points` (floor, gather the 4 neighbours, lerp)."""
    b, h, w, c = elevation_map.shape
    lead = xy.shape[1:-1]
    pts = xy.reshape(b, -1, 2)
    fi = ((pts[..., 0] + length_x / 2) * ((h - 1) / length_x)).clamp(0, h - 1)
    fj = ((pts[..., 1] + length_y / 2) * ((w - 1) / length_y)).clamp(0, w - 1)
    i0 = fi.floor().clamp(max=h - 2).long()
    j0 = fj.floor().clamp(max=w - 2).long()
    ti = (fi - i0.to(fi.dtype)).unsqueeze(-1)
    tj = (fj - j0.to(fj.dtype)).unsqueeze(-1)
    flat = elevation_map.reshape(b, h * w, c)

    def corner(i: torch.Tensor, j: torch.Tensor) -> torch.Tensor:
        index = (i * w + j).unsqueeze(-1).expand(-1, -1, c)
        return torch.gather(flat, 1, index)

    top = torch.lerp(corner(i0, j0), corner(i0, j0 + 1), tj)
    bottom = torch.lerp(corner(i0 + 1, j0), corner(i0 + 1, j0 + 1), tj)
    return torch.lerp(top, bottom, ti).reshape(b, *lead, c)


def sample_patches_cf(
    map_cf: torch.Tensor, centres: torch.Tensor, offsets: torch.Tensor, length_x: float, length_y: float
) -> torch.Tensor:
    """Patches of a channels-first map around ``centres (B, N, 2)`` [m] with ``offsets (P*P, 2)`` [m].

    Returns ``(B, N, P*P, C)``; the step is in metres, independent of the map resolution."""
    return sample_points_cf(map_cf, centres.unsqueeze(2) + offsets, length_x, length_y)


def sample_patch_inputs(
    map_cf: torch.Tensor, centres: torch.Tensor, offsets: torch.Tensor, length_x: float, length_y: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """What a patch token reads, without sampling the x/y channels at every patch point:
    ``(patch_z (B, N, P*P), centre_xyz (B, N, C))`` for a channels-first map ``(B, C, H, W)`` whose last
    channel is the elevation.

    Equal to ``p = sample_patches_cf(...)``'s ``(p[..., -1], p[:, :, P*P // 2])`` (bilinear sampling is
    per channel, and the middle offset is ``(0, 0)``), with a third of the patch samples and of their
    backward pass: the patch tensors are the largest ones of DELTA's forward pass.
    """
    z = _grid_sample(map_cf[:, -1:], centres.unsqueeze(2) + offsets, length_x, length_y)[:, 0]
    return z, sample_points_cf(map_cf, centres.unsqueeze(2), length_x, length_y)[:, :, 0]


def centre_relative(patch_z: torch.Tensor) -> torch.Tensor:
    """Centre-relative elevations of flattened odd patches ``(..., P*P)``: each value minus the centre's."""
    return patch_z - patch_z[..., patch_z.shape[-1] // 2 : patch_z.shape[-1] // 2 + 1]
