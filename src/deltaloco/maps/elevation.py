"""Robot-centred, yaw-aligned elevation map sampling (torch, all environments in one pass).

Layout (docs/architecture.md): the map ``M`` is ``(N, H, W, 3)``, row ``i`` along the base x axis at
``x_i = -Lx/2 + i * Lx/(H-1)``, column ``j`` along the base y axis at ``y_j = -Ly/2 + j * Ly/(W-1)``.

Frame choice. The *sampling positions* are yaw-aligned: the grid is laid on the ground plane around the
base, rotated by the base yaw only, so the map always covers the same horizontal patch of terrain
whatever the roll and pitch are (as an elevation mapper's robot-centric map does). Each sampled terrain
point ``p_w = (x_w, y_w, h(x_w, y_w))`` is then expressed in the base frame:

- ``full_orientation=True`` (default, the paper's "base-frame (x, y, z) coordinates"):
  ``p_b = R(q)^T (p_w - base_pos)`` with the full base rotation; on level ground with no roll/pitch the
  x, y channels equal the grid coordinates above and z is the height relative to the base.
- ``full_orientation=False``: ``p_b = R_z(yaw)^T (p_w - base_pos)``; the x, y channels are exactly the
  grid coordinates and z is ``h - base_z``.

Quaternions are (x, y, z, w).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

HeightFn = Callable[[torch.Tensor], torch.Tensor]
"""``height_fn(xy: (..., 2) [m, world]) -> (...) [m]``: terrain height, e.g. the terrain's torch query."""


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate ``v (..., 3)`` by unit quaternions ``q (..., 4)`` (x, y, z, w); broadcasting over ``...``."""
    qv, w = q[..., :3], q[..., 3:4]
    t = 2.0 * torch.linalg.cross(qv.expand_as(v), v, dim=-1)
    return v + w * t + torch.linalg.cross(qv.expand_as(v), t, dim=-1)


def quat_rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate ``v (..., 3)`` by the inverse of ``q (..., 4)`` (x, y, z, w): world -> body frame."""
    conj = torch.cat([-q[..., :3], q[..., 3:4]], dim=-1)
    return quat_rotate(conj, v)


def yaw_from_quat(q: torch.Tensor) -> torch.Tensor:
    """Heading angle [rad] ``(...)`` of quaternions ``(..., 4)`` (x, y, z, w), in (-pi, pi]."""
    x, y, z, w = q.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_quat(q: torch.Tensor) -> torch.Tensor:
    """The heading-only part of ``q (..., 4)``: a rotation about world z by ``yaw_from_quat(q)``."""
    half = 0.5 * yaw_from_quat(q)
    zeros = torch.zeros_like(half)
    return torch.stack([zeros, zeros, torch.sin(half), torch.cos(half)], dim=-1)


def grid_offsets(
    rows: int, cols: int, length_x: float, length_y: float, device: torch.device | str = "cpu"
) -> torch.Tensor:
    """Base-frame xy of the map cells, ``(H, W, 2)`` [m], rows along x and columns along y."""
    xs = torch.linspace(-0.5 * length_x, 0.5 * length_x, rows, device=device)
    ys = torch.linspace(-0.5 * length_y, 0.5 * length_y, cols, device=device)
    gx, gy = torch.meshgrid(xs, ys, indexing="ij")
    return torch.stack([gx, gy], dim=-1)


class ElevationMapSampler:
    """Samples the ``(N, H, W, 3)`` base-frame elevation map for all environments at once.

    Args:
        rows: H, cells along base x (>= 2).
        cols: W, cells along base y (>= 2).
        length_x: map extent along x [m] (> 0), centred on the base.
        length_y: map extent along y [m] (> 0), centred on the base.
        full_orientation: express points with the full base rotation (True) or the heading only (False).
        device: torch device of all buffers.
    """

    def __init__(
        self,
        *,
        rows: int,
        cols: int,
        length_x: float,
        length_y: float,
        full_orientation: bool = True,
        device: torch.device | str = "cpu",
    ) -> None:
        if rows < 2 or cols < 2:
            raise ValueError(f"map rows and cols must both be >= 2, got rows={rows}, cols={cols}")
        if length_x <= 0.0 or length_y <= 0.0:
            raise ValueError(f"map lengths must be > 0 m, got length_x={length_x}, length_y={length_y}")
        self.rows, self.cols = int(rows), int(cols)
        self.length_x, self.length_y = float(length_x), float(length_y)
        self.full_orientation = bool(full_orientation)
        self.device = torch.device(device)
        self.offsets = grid_offsets(self.rows, self.cols, self.length_x, self.length_y, self.device)

    @property
    def num_cells(self) -> int:
        return self.rows * self.cols

    def query_xy(self, base_pos: torch.Tensor, base_quat: torch.Tensor) -> torch.Tensor:
        """World xy of every cell, ``(N, H, W, 2)`` [m], from ``base_pos (N, 3)`` and ``base_quat (N, 4)``."""
        yaw = yaw_from_quat(base_quat)
        c, s = torch.cos(yaw)[:, None, None], torch.sin(yaw)[:, None, None]
        ox, oy = self.offsets[..., 0], self.offsets[..., 1]
        wx = base_pos[:, 0, None, None] + c * ox - s * oy
        wy = base_pos[:, 1, None, None] + s * ox + c * oy
        return torch.stack([wx, wy], dim=-1)

    def to_base_frame(
        self, xy_w: torch.Tensor, heights: torch.Tensor, base_pos: torch.Tensor, base_quat: torch.Tensor
    ) -> torch.Tensor:
        """Terrain points ``(xy_w (N, H, W, 2), heights (N, H, W))`` [m, world] -> ``(N, H, W, 3)`` base frame."""
        p_w = torch.cat([xy_w, heights.unsqueeze(-1)], dim=-1) - base_pos[:, None, None, :]
        q = base_quat if self.full_orientation else yaw_quat(base_quat)
        return quat_rotate_inverse(q[:, None, None, :], p_w)

    def sample(
        self, height_fn: HeightFn, base_pos: torch.Tensor, base_quat: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Clean map. Returns ``(map (N, H, W, 3) base frame, xy_w (N, H, W, 2), heights (N, H, W))`` [m]."""
        xy_w = self.query_xy(base_pos, base_quat)
        heights = height_fn(xy_w)
        return self.to_base_frame(xy_w, heights, base_pos, base_quat), xy_w, heights
