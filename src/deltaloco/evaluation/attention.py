"""Attention metrics of DELTA encoders (the paper's Table V and attention figure), pure torch.

Frames. DELTA's sampling locations are metric points of the elevation-map grid, which the env lays on
the ground yaw-aligned around the base (docs/environment.md): a map point ``(x, y)`` [m] is the world
point ``base_xy + R_z(yaw) (x, y)``. The map grid has ``H`` rows along x at ``x_i = -Lx/2 + i Lx/(H-1)``
and ``W`` columns along y at ``y_j = -Ly/2 + j Ly/(W-1)`` (docs/architecture.md).

Metrics (definitions in docs/evaluation.md):

- GT steppable-surface ratio: share of the final layer's ``N_h * K`` sampling points whose world location
  lies on a steppable terrain cell.
- FT attention ratio: the head-averaged attention (each head's softmax divided by ``N_h``, so the ``N_h K``
  weights sum to 1), splatted bilinearly onto the map's grid nodes, read bilinearly at a future
  touchdown, divided by the uniform weight ``1 / (N_h K)``.
"""

from __future__ import annotations

from collections.abc import Callable

import torch


def map_to_world(points: torch.Tensor, base_xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Map-frame points ``(B, P, 2)`` [m] -> world xy ``(B, P, 2)`` [m] for base ``xy (B, 2)``, ``yaw (B,)``."""
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    x, y = points[..., 0], points[..., 1]
    return torch.stack([base_xy[:, None, 0] + c * x - s * y, base_xy[:, None, 1] + s * x + c * y], dim=-1)


def world_to_map(points: torch.Tensor, base_xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """World xy ``(B, P, 2)`` [m] -> map-frame points ``(B, P, 2)`` [m] (inverse of :func:`map_to_world`)."""
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    dx, dy = points[..., 0] - base_xy[:, None, 0], points[..., 1] - base_xy[:, None, 1]
    return torch.stack([c * dx + s * dy, -s * dx + c * dy], dim=-1)


def head_averaged_attention(attention: torch.Tensor) -> torch.Tensor:
    """Per-head normalised attention ``(B, N_h, K)`` -> head-averaged weights ``(B, N_h * K)`` summing to 1.

    Each head's ``K`` weights are renormalised (they already sum to 1 for a softmax) and divided by ``N_h``.
    """
    if attention.dim() != 3:
        raise ValueError(f"attention must be (B, N_h, K), got shape {tuple(attention.shape)}")
    a = attention / attention.sum(dim=-1, keepdim=True).clamp_min(1e-12)
    return (a / attention.shape[1]).reshape(attention.shape[0], -1)


def _fractional_index(
    points: torch.Tensor, rows: int, cols: int, length_x: float, length_y: float
) -> tuple[torch.Tensor, torch.Tensor]:
    u = (points[..., 0] + 0.5 * length_x) * ((rows - 1) / length_x)
    v = (points[..., 1] + 0.5 * length_y) * ((cols - 1) / length_y)
    return u, v


def _check_grid(rows: int, cols: int, length_x: float, length_y: float) -> None:
    if rows < 2 or cols < 2 or length_x <= 0 or length_y <= 0:
        raise ValueError(
            f"need rows, cols >= 2 and length_x, length_y > 0 [m]; got {rows}, {cols}, {length_x}, {length_y}"
        )


def splat_bilinear(
    points: torch.Tensor, weights: torch.Tensor, *, rows: int, cols: int, length_x: float, length_y: float
) -> torch.Tensor:
    """Distribute ``weights (B, P)`` at map points ``(B, P, 2)`` [m] over the ``(H, W)`` grid nodes.

    Each point gives its weight to the 4 nodes around it with bilinear weights (the adjoint of bilinear
    interpolation), so the grid sums to ``weights.sum(-1)``; points outside the map are clamped to its
    border (DELTA's locations are bounded inside it). Returns ``(B, H, W)``.
    """
    _check_grid(rows, cols, length_x, length_y)
    if points.shape[:-1] != weights.shape or points.shape[-1] != 2 or points.dim() != 3:
        raise ValueError(
            f"points must be (B, P, 2) and weights (B, P); got {tuple(points.shape)}, {tuple(weights.shape)}"
        )
    u, v = _fractional_index(points, rows, cols, length_x, length_y)
    u, v = u.clamp(0, rows - 1), v.clamp(0, cols - 1)
    i0 = u.floor().clamp(max=rows - 2)
    j0 = v.floor().clamp(max=cols - 2)
    fu, fv = u - i0, v - j0
    i0, j0 = i0.long(), j0.long()
    idx = torch.stack(
        [i0 * cols + j0, i0 * cols + j0 + 1, (i0 + 1) * cols + j0, (i0 + 1) * cols + j0 + 1], -1
    )
    w = torch.stack([(1 - fu) * (1 - fv), (1 - fu) * fv, fu * (1 - fv), fu * fv], -1) * weights[..., None]
    grid = torch.zeros(points.shape[0], rows * cols, dtype=weights.dtype, device=weights.device)
    grid.scatter_add_(1, idx.reshape(points.shape[0], -1), w.reshape(points.shape[0], -1).to(weights.dtype))
    return grid.reshape(points.shape[0], rows, cols)


def read_bilinear(
    grid: torch.Tensor, points: torch.Tensor, *, length_x: float, length_y: float
) -> torch.Tensor:
    """Bilinear value of node ``grid (B, H, W)`` at map points ``(B, Q, 2)`` [m] -> ``(B, Q)``; 0 outside."""
    b, rows, cols = grid.shape
    _check_grid(rows, cols, length_x, length_y)
    u, v = _fractional_index(points, rows, cols, length_x, length_y)
    inside = (u >= 0) & (u <= rows - 1) & (v >= 0) & (v <= cols - 1)
    u, v = u.clamp(0, rows - 1), v.clamp(0, cols - 1)
    i0 = u.floor().clamp(max=rows - 2)
    j0 = v.floor().clamp(max=cols - 2)
    fu, fv = u - i0, v - j0
    i0, j0 = i0.long(), j0.long()
    flat = grid.reshape(b, -1)

    def at(i: torch.Tensor, j: torch.Tensor) -> torch.Tensor:
        return torch.gather(flat, 1, i * cols + j)

    top = at(i0, j0) * (1 - fv) + at(i0, j0 + 1) * fv
    bottom = at(i0 + 1, j0) * (1 - fv) + at(i0 + 1, j0 + 1) * fv
    return torch.where(inside, top * (1 - fu) + bottom * fu, torch.zeros_like(top))


def gt_steppable_ratio(
    sampling_locations: torch.Tensor,
    base_xy: torch.Tensor,
    yaw: torch.Tensor,
    steppable_at: Callable[[torch.Tensor], torch.Tensor],
) -> torch.Tensor:
    """Fraction of final-layer sampling points on steppable terrain, ``(B,)`` in [0, 1].

    Args:
        sampling_locations: ``(B, N_h, K, 2)`` [m, map frame] final-layer locations.
        base_xy: ``(B, 2)`` [m] world base position; yaw: ``(B,)`` [rad] base heading.
        steppable_at: world ``xy (..., 2)`` -> ``(...)`` bool (e.g. ``HeightQuery.steppable_at``).
    """
    if sampling_locations.dim() != 4 or sampling_locations.shape[-1] != 2:
        raise ValueError(f"sampling_locations must be (B, N_h, K, 2), got {tuple(sampling_locations.shape)}")
    pts = sampling_locations.reshape(sampling_locations.shape[0], -1, 2)
    return steppable_at(map_to_world(pts, base_xy, yaw)).float().mean(dim=-1)


def attention_at(
    sampling_locations: torch.Tensor,
    attention: torch.Tensor,
    query: torch.Tensor,
    *,
    rows: int,
    cols: int,
    length_x: float,
    length_y: float,
) -> torch.Tensor:
    """Splatted head-averaged attention read at map points ``query (B, Q, 2)`` [m], relative to uniform.

    ``sampling_locations (B, N_h, K, 2)`` [m] and ``attention (B, N_h, K)`` of the final layer. Returns
    ``(B, Q)``: the read value times ``N_h * K`` (1 = the weight one point gets under uniform attention).
    """
    b, n_h, k = attention.shape
    grid = splat_bilinear(
        sampling_locations.reshape(b, n_h * k, 2),
        head_averaged_attention(attention),
        rows=rows,
        cols=cols,
        length_x=length_x,
        length_y=length_y,
    )
    return read_bilinear(grid, query, length_x=length_x, length_y=length_y) * (n_h * k)
