"""The torch height / steppable query."""

import numpy as np
import pytest
import torch

from deltaloco.terrain import HeightQuery, build_training_grid


@pytest.fixture(scope="module")
def grid(small_grid_cfg):
    return build_training_grid(small_grid_cfg, seed=0)


@pytest.fixture(scope="module")
def query(grid):
    return HeightQuery.from_terrain(grid)


def grid_xy(grid, i, j):
    return np.stack([grid.origin[0] + j * grid.resolution, grid.origin[1] + i * grid.resolution], -1)


def test_matches_array_at_grid_points(grid, query):
    rng = np.random.default_rng(0)
    i = rng.integers(0, grid.shape[0], 5000)
    j = rng.integers(0, grid.shape[1], 5000)
    xy = torch.as_tensor(grid_xy(grid, i, j))
    torch.testing.assert_close(query.height_at(xy), torch.as_tensor(grid.heights[i, j]), atol=1e-5, rtol=0)
    assert torch.equal(query.steppable_at(xy), torch.as_tensor(grid.steppable[i, j]))


def test_bilinear_between_points(grid, query):
    rng = np.random.default_rng(1)
    i = rng.integers(0, grid.shape[0] - 1, 4000)
    j = rng.integers(0, grid.shape[1] - 1, 4000)
    fu, fv = rng.uniform(0, 1, 4000), rng.uniform(0, 1, 4000)
    xy = grid_xy(grid, i + fv, j + fu)
    h = grid.heights.astype(np.float64)
    expect = (
        h[i, j] * (1 - fu) * (1 - fv)
        + h[i, j + 1] * fu * (1 - fv)
        + h[i + 1, j] * (1 - fu) * fv
        + h[i + 1, j + 1] * fu * fv
    )
    got = query.height_at(torch.as_tensor(xy))
    torch.testing.assert_close(got.double(), torch.as_tensor(expect), atol=2e-4, rtol=0)
    # linear along an edge: the midpoint is the mean of its two ends
    mid = query.height_at(torch.as_tensor(grid_xy(grid, i, j + 0.5)))
    torch.testing.assert_close(
        mid.double(), torch.as_tensor(0.5 * (h[i, j] + h[i, j + 1])), atol=2e-4, rtol=0
    )


def test_nearest_cell_steppability(grid, query):
    ny, nx = grid.shape
    i, j = np.array([ny // 4, ny // 2, 3 * ny // 4]), np.array([nx // 4, nx // 2, 3 * nx // 4])
    off = np.array([0.3, -0.4])  # within half a cell of (i, j)
    xy = torch.as_tensor(grid_xy(grid, i + off[1], j + off[0]))
    assert torch.equal(query.steppable_at(xy), torch.as_tensor(grid.steppable[i, j]))


def test_shapes_clamping_and_errors(grid, query):
    xy = torch.zeros(3, 4, 5, 2)
    assert query.height_at(xy).shape == (3, 4, 5) and query.steppable_at(xy).dtype == torch.bool
    far = torch.tensor([[-100.0, -100.0], [1e3, 1e3]])
    torch.testing.assert_close(query.height_at(far), torch.as_tensor(grid.heights[[0, -1], [0, -1]]))
    with pytest.raises(ValueError, match="last dimension of 2"):
        query.height_at(torch.zeros(4, 3))
    moved = query.to("cpu")
    assert torch.equal(moved.height_at(far), query.height_at(far))
    assert torch.equal(query.height(far), query.height_at(far))  # the brief's names are aliases
    assert torch.equal(query.steppable(far), query.steppable_at(far))
