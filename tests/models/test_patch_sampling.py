"""Bilinear map sampling: fast grid_sample path vs the plain reference, analytic planes, patch layout."""

import pytest
import torch

from deltaloco.models.patch_sampling import (
    centre_relative,
    channels_first,
    patch_offsets,
    sample_patch_inputs,
    sample_patches_cf,
    sample_points,
    sample_points_reference,
)

LX, LY = 2.0, 1.2


def grid_map(rows: int, cols: int, z: torch.Tensor) -> torch.Tensor:
    """(B, rows, cols, 3) map of base-frame points on the regular grid with heights z (B, rows, cols)."""
    xs = torch.linspace(-LX / 2, LX / 2, rows, dtype=z.dtype)
    ys = torch.linspace(-LY / 2, LY / 2, cols, dtype=z.dtype)
    gx, gy = torch.meshgrid(xs, ys, indexing="ij")
    return torch.stack((gx.expand_as(z), gy.expand_as(z), z), dim=-1)


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-12), (torch.float32, 1e-5)])
@pytest.mark.parametrize("shape", [(26, 16), (41, 25), (5, 3)])
def test_fast_matches_reference(dtype, tol, shape):
    gen = torch.Generator().manual_seed(1)
    m = torch.randn(3, *shape, 3, generator=gen, dtype=dtype)
    # Inside, on grid lines, on the exact border and outside (clamped to the border by both).
    xy = (torch.rand(3, 7, 5, 2, generator=gen, dtype=dtype) * 2.4 - 1.2) * torch.tensor(
        [LX / 2, LY / 2], dtype=dtype
    )
    xy[0, 0, 0] = torch.tensor([LX / 2, LY / 2], dtype=dtype)
    xy[0, 0, 1] = torch.tensor([-LX / 2, -LY / 2], dtype=dtype)
    xy[0, 0, 2] = torch.tensor([0.0, 0.0], dtype=dtype)
    fast = sample_points(m, xy, LX, LY)
    ref = sample_points_reference(m, xy, LX, LY)
    assert fast.shape == (3, 7, 5, 3) and fast.dtype == dtype
    torch.testing.assert_close(fast, ref, atol=tol, rtol=tol)


def test_grid_nodes_return_cell_values():
    m = torch.randn(1, 26, 16, 3, dtype=torch.float64)
    i, j = 7, 11
    xy = torch.tensor([[[[-LX / 2 + i * LX / 25, -LY / 2 + j * LY / 15]]]], dtype=torch.float64)
    torch.testing.assert_close(sample_points(m, xy, LX, LY)[0, 0, 0], m[0, i, j])


def test_gradient_wrt_locations_matches_plane_slope():
    a, b = 0.3, -0.7
    m = grid_map(26, 16, torch.zeros(1, 26, 16, dtype=torch.float64))
    m[..., 2] = a * m[..., 0] + b * m[..., 1]
    xy = torch.tensor([[[[0.13, -0.21]]]], dtype=torch.float64, requires_grad=True)
    sample_points(m, xy, LX, LY)[..., 2].sum().backward()
    torch.testing.assert_close(xy.grad[0, 0, 0], torch.tensor([a, b], dtype=torch.float64))


@pytest.mark.parametrize("shape", [(26, 16), (41, 25)])
def test_plane_patches_give_analytic_centre_relative_elevations(shape):
    a, b, c = 0.4, -0.25, 0.1
    m = grid_map(*shape, torch.zeros(2, *shape, dtype=torch.float64))
    m[..., 2] = a * m[..., 0] + b * m[..., 1] + c
    offsets = patch_offsets(3, 0.08, dtype=torch.float64)
    centres = torch.tensor([[[0.31, -0.17], [-0.55, 0.2]], [[0.0, 0.0], [0.6, 0.25]]], dtype=torch.float64)
    patch = sample_patches_cf(channels_first(m), centres, offsets, LX, LY)
    assert patch.shape == (2, 2, 9, 3)
    rel = centre_relative(patch[..., 2])
    expected = (a * offsets[:, 0] + b * offsets[:, 1]).expand_as(rel)
    torch.testing.assert_close(rel, expected)
    torch.testing.assert_close(patch[..., 4, :2], centres)  # the middle sample is the centre itself


def test_patch_offsets_layout_and_validation():
    off = patch_offsets(3, 0.08)
    assert off.shape == (9, 2)
    torch.testing.assert_close(off[0], torch.tensor([-0.08, -0.08]))
    torch.testing.assert_close(off[1], torch.tensor([-0.08, 0.0]))  # second entry steps along y
    torch.testing.assert_close(off[4], torch.zeros(2))
    assert patch_offsets(9, 0.08).abs().max().item() == pytest.approx(0.32)
    with pytest.raises(ValueError, match="odd positive"):
        patch_offsets(4, 0.08)
    with pytest.raises(ValueError, match="positive length"):
        patch_offsets(3, 0.0)


@pytest.mark.parametrize("size", [3, 9])
def test_patch_inputs_equal_full_patches_in_value_and_gradient(size):
    gen = torch.Generator().manual_seed(4)
    m = channels_first(torch.randn(2, 26, 16, 3, generator=gen, dtype=torch.float64))
    centres = (torch.rand(2, 6, 2, generator=gen, dtype=torch.float64) - 0.5) * torch.tensor([1.2, 0.5])
    offsets = patch_offsets(size, 0.08, dtype=torch.float64)
    a = centres.clone().requires_grad_(True)
    full = sample_patches_cf(m, a, offsets, LX, LY)
    b = centres.clone().requires_grad_(True)
    patch_z, centre_xyz = sample_patch_inputs(m, b, offsets, LX, LY)
    assert patch_z.shape == (2, 6, size * size) and centre_xyz.shape == (2, 6, 3)
    torch.testing.assert_close(patch_z, full[..., 2], rtol=0, atol=1e-12)
    torch.testing.assert_close(centre_xyz, full[:, :, size * size // 2], rtol=0, atol=1e-12)
    weights = torch.randn(size * size, generator=gen, dtype=torch.float64)
    ((full[..., 2] * weights).sum() + full[:, :, size * size // 2].pow(2).sum()).backward()
    ((patch_z * weights).sum() + centre_xyz.pow(2).sum()).backward()
    torch.testing.assert_close(b.grad, a.grad, rtol=0, atol=1e-10)
