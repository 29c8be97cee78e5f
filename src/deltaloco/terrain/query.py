"""Vectorised torch lookups of terrain height and steppability at arbitrary world points.

Used by the elevation-map sampler (millions of points per step on the GPU) and by attention metrics.
Points outside the grid are clamped to its border (which is flat ground).
"""

from __future__ import annotations

import torch

from deltaloco.terrain.terrain_map import TerrainMap


class HeightQuery:
    """Bilinear height and nearest-cell steppability of a :class:`TerrainMap`, on a torch device.

    Args:
        heights: ``(ny, nx)`` [m], ``heights[i, j]`` at world ``(x0 + j * res, y0 + i * res)``.
        steppable: ``(ny, nx) bool``.
        resolution: grid spacing [m].
        origin: world ``(x0, y0)`` of ``heights[0, 0]`` [m].
        device: where the tables live and queries run.
    """

    def __init__(
        self,
        *,
        heights: torch.Tensor,
        steppable: torch.Tensor,
        resolution: float,
        origin: tuple[float, float],
        device: str | torch.device = "cpu",
    ) -> None:
        if heights.ndim != 2 or heights.shape != steppable.shape or min(heights.shape) < 2:
            raise ValueError(
                f"heights and steppable must be equal (ny, nx) shapes with ny, nx >= 2; "
                f"got {tuple(heights.shape)}, {tuple(steppable.shape)}"
            )
        if resolution <= 0:
            raise ValueError(f"resolution must be > 0, got {resolution}")
        self.ny, self.nx = heights.shape
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.device = torch.device(device)
        self._h = heights.to(self.device, torch.float32).reshape(-1).contiguous()
        self._s = steppable.to(self.device, torch.bool).reshape(-1).contiguous()

    @classmethod
    def from_terrain(cls, terrain: TerrainMap, *, device: str | torch.device = "cpu") -> HeightQuery:
        return cls(
            heights=torch.from_numpy(terrain.heights.copy()),
            steppable=torch.from_numpy(terrain.steppable.copy()),
            resolution=terrain.resolution,
            origin=terrain.origin,
            device=device,
        )

    def to(self, device: str | torch.device) -> HeightQuery:
        """A copy on ``device``."""
        return HeightQuery(
            heights=self._h.reshape(self.ny, self.nx),
            steppable=self._s.reshape(self.ny, self.nx),
            resolution=self.resolution,
            origin=self.origin,
            device=device,
        )

    def _grid(self, xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if xy.shape[-1] != 2:
            raise ValueError(
                f"xy must have a last dimension of 2 (world x, y in m), got shape {tuple(xy.shape)}"
            )
        # grid coordinates in the caller's precision (float64 stays exact at grid points far from the
        # origin); the interpolation itself runs in float32
        xy = xy.to(self.device)
        if not xy.is_floating_point():
            xy = xy.float()
        u = ((xy[..., 0] - self.origin[0]) / self.resolution).clamp(0, self.nx - 1)
        v = ((xy[..., 1] - self.origin[1]) / self.resolution).clamp(0, self.ny - 1)
        return u, v

    def height_at(self, xy: torch.Tensor) -> torch.Tensor:
        """Bilinear terrain height [m] at world points ``xy (..., 2)`` [m] -> ``(...)`` float32."""
        u, v = self._grid(xy)
        j0 = u.floor().clamp(max=self.nx - 2)
        i0 = v.floor().clamp(max=self.ny - 2)
        fu, fv = (u - j0).float(), (v - i0).float()
        k = i0.long() * self.nx + j0.long()
        h00, h01 = self._h[k], self._h[k + 1]
        h10, h11 = self._h[k + self.nx], self._h[k + self.nx + 1]
        top = h00 + (h01 - h00) * fu
        bottom = h10 + (h11 - h10) * fu
        return top + (bottom - top) * fv

    @property
    def steppable_cells(self) -> torch.Tensor:
        """The table :meth:`steppable_at` reads: ``(ny * nx,) bool``, row-major (cell ``(i, j)`` at
        ``i * nx + j``)."""
        return self._s

    def steppable_at(self, xy: torch.Tensor) -> torch.Tensor:
        """Steppability of the grid point nearest to each world point ``xy (..., 2)`` [m] -> ``(...)`` bool."""
        u, v = self._grid(xy)
        return self._s[v.round().long() * self.nx + u.round().long()]

    # the names the terrain brief uses; same functions
    height = height_at
    steppable = steppable_at
