"""Attention metrics on constructed cases with known answers (pure torch, no simulator)."""

import math

import pytest
import torch

from deltaloco.evaluation.attention import (
    attention_at,
    gt_steppable_ratio,
    head_averaged_attention,
    map_to_world,
    read_bilinear,
    splat_bilinear,
    world_to_map,
)
from deltaloco.terrain import HeightQuery

ROWS, COLS, LX, LY = 26, 16, 2.0, 1.2
N_H, K = 4, 8
GRID = dict(rows=ROWS, cols=COLS, length_x=LX, length_y=LY)


def node(i: int, j: int) -> list[float]:
    """Map-frame position [m] of grid node (row i, column j)."""
    return [-LX / 2 + i * LX / (ROWS - 1), -LY / 2 + j * LY / (COLS - 1)]


def distinct_nodes(batch: int = 1) -> torch.Tensor:
    """(B, N_h, K, 2) sampling locations on 32 different grid nodes, two cells apart."""
    pts = [node(2 + 3 * (p % 8), 2 + 3 * (p // 8)) for p in range(N_H * K)]
    return torch.tensor(pts).reshape(1, N_H, K, 2).expand(batch, -1, -1, -1).clone()


def test_all_attention_on_the_touchdown_cell_gives_nh_times_k():
    loc = distinct_nodes()
    att = torch.zeros(1, N_H, K)
    att[0, :, 3] = 1.0  # every head puts all of its weight on its point 3 ...
    loc[0, :, 3] = torch.tensor(node(12, 7))  # ... and all those points sit on the touchdown node
    td = torch.tensor([[node(12, 7)]])
    assert attention_at(loc, att, td, **GRID).item() == pytest.approx(N_H * K)


def test_uniform_attention_gives_one():
    loc = distinct_nodes()
    att = torch.full((1, N_H, K), 1.0 / K)
    td = loc[:, 1, 5][:, None]  # touchdown on the node of one sampling point
    assert attention_at(loc, att, td, **GRID).item() == pytest.approx(1.0)
    far = torch.tensor([[node(0, 15)]])  # a node no point touches
    assert attention_at(loc, att, far, **GRID).item() == pytest.approx(0.0)


def test_head_average_sums_to_one_and_splat_conserves_mass():
    att = torch.softmax(torch.randn(3, N_H, K), -1)
    w = head_averaged_attention(att)
    assert w.shape == (3, N_H * K) and torch.allclose(w.sum(-1), torch.ones(3))
    pts = (torch.rand(3, N_H * K, 2) - 0.5) * torch.tensor([LX, LY])
    grid = splat_bilinear(pts, w, **GRID)
    assert grid.shape == (3, ROWS, COLS) and torch.allclose(grid.sum((1, 2)), torch.ones(3))
    # bilinear read of a linear function of the grid: reading at a point inside one cell interpolates
    assert read_bilinear(grid, torch.tensor([[[5.0, 0.0]]] * 3), length_x=LX, length_y=LY).abs().sum() == 0


def test_read_bilinear_interpolates_a_plane():
    i = torch.arange(ROWS, dtype=torch.float64)[:, None]
    j = torch.arange(COLS, dtype=torch.float64)[None, :]
    plane = (2.0 * i - 0.5 * j + 1.0)[None]
    q = torch.tensor([[[0.123, -0.231], [-0.9, 0.55]]], dtype=torch.float64)
    u = (q[..., 0] + LX / 2) * (ROWS - 1) / LX
    v = (q[..., 1] + LY / 2) * (COLS - 1) / LY
    got = read_bilinear(plane, q, length_x=LX, length_y=LY)
    assert torch.allclose(got, 2.0 * u - 0.5 * v + 1.0)


def test_frames_round_trip_and_yaw():
    base, yaw = torch.tensor([[3.0, -2.0]]), torch.tensor([math.pi / 2])
    p = torch.tensor([[[1.0, 0.0], [0.0, 0.5]]])
    w = map_to_world(p, base, yaw)
    assert torch.allclose(w, torch.tensor([[[3.0, -1.0], [2.5, -2.0]]]), atol=1e-6)  # forward = +y
    assert torch.allclose(world_to_map(w, base, yaw), p, atol=1e-6)


@pytest.fixture
def stones():
    """Steppable only for world x < 5 m (a 'stone' half-plane); a gap beyond."""
    res = 0.02
    ny, nx = 300, 600  # 6 m x 12 m from the origin
    steppable = torch.zeros(ny, nx, dtype=torch.bool)
    steppable[:, : int(5.0 / res)] = True
    return HeightQuery(heights=torch.zeros(ny, nx), steppable=steppable, resolution=res, origin=(0.0, 0.0))


def test_gt_steppable_ratio_all_on_stones_and_all_in_gaps(stones):
    loc = (torch.rand(2, N_H, K, 2) - 0.5) * torch.tensor([1.2, 1.0])  # within +-0.6 m x +-0.5 m
    base = torch.tensor([[2.0, 3.0], [8.0, 3.0]])  # first over the stones, second over the gap
    yaw = torch.tensor([0.3, -0.7])
    ratio = gt_steppable_ratio(loc, base, yaw, stones.steppable_at)
    assert ratio.tolist() == [1.0, 0.0]


def test_gt_steppable_ratio_counts_the_share(stones):
    loc = torch.zeros(1, N_H, K, 2)
    loc[0, :, :2, 0] = 1.0  # 8 of 32 points 1 m ahead: across the edge at x = 5 m
    ratio = gt_steppable_ratio(loc, torch.tensor([[4.5, 3.0]]), torch.tensor([0.0]), stones.steppable_at)
    assert ratio.item() == pytest.approx(24 / 32)


def test_bad_shapes_are_rejected():
    with pytest.raises(ValueError, match="B, N_h, K"):
        head_averaged_attention(torch.ones(4, 8))
    with pytest.raises(ValueError, match="rows, cols >= 2"):
        splat_bilinear(torch.zeros(1, 2, 2), torch.ones(1, 2), rows=1, cols=4, length_x=1.0, length_y=1.0)
