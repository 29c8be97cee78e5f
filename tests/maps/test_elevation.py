import math

import pytest
import torch

from deltaloco.maps import ElevationMapSampler, quat_rotate, quat_rotate_inverse, yaw_from_quat


def _quat_rpy(roll: float, pitch: float, yaw: float) -> torch.Tensor:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return torch.tensor(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def _sampler(full: bool = True) -> ElevationMapSampler:
    return ElevationMapSampler(rows=26, cols=16, length_x=2.0, length_y=1.2, full_orientation=full)


def test_grid_layout_and_flat_terrain():
    s = _sampler()
    base = torch.tensor([[3.0, -2.0, 0.45], [0.0, 0.0, 1.0]])
    quat = torch.tensor([[0.0, 0.0, 0.0, 1.0]] * 2)
    m, _, _ = s.sample(lambda xy: torch.full(xy.shape[:-1], 0.2), base, quat)
    assert m.shape == (2, 26, 16, 3)
    assert torch.allclose(m[0, :, 0, 0], torch.linspace(-1.0, 1.0, 26))
    assert torch.allclose(m[0, 0, :, 1], torch.linspace(-0.6, 0.6, 16))
    assert torch.allclose(m[..., 2], (0.2 - base[:, 2])[:, None, None].expand(2, 26, 16))


def test_slope_exact_and_rotates_with_yaw():
    s = _sampler()
    slope = 0.3
    h = lambda xy: slope * xy[..., 0]  # noqa: E731 rises along world x
    base = torch.tensor([[1.0, 2.0, 0.5]])
    m0, _, _ = s.sample(h, base, _quat_rpy(0, 0, 0)[None])
    x = torch.linspace(-1.0, 1.0, 26)[:, None].expand(26, 16)
    assert torch.allclose(m0[0, ..., 2], slope * (1.0 + x) - 0.5, atol=1e-6)
    # Facing world +y: base x is world y, base y is world -x, so the slope now runs along the columns.
    m90, xy_w, _ = s.sample(h, base, _quat_rpy(0, 0, math.pi / 2)[None])
    y = torch.linspace(-0.6, 0.6, 16)[None, :].expand(26, 16)
    assert torch.allclose(m90[0, ..., 2], slope * (1.0 - y) - 0.5, atol=1e-5)
    assert torch.allclose(m90[0, ..., :2], m0[0, ..., :2], atol=1e-5)
    assert torch.allclose(xy_w[0, -1, 8 - 1], torch.tensor([1.0 + 0.04, 3.0]), atol=1e-5)


def test_stepped_terrain_exact():
    s = _sampler()
    h = lambda xy: 0.1 * torch.floor(xy[..., 0] / 0.3)  # noqa: E731
    base = torch.tensor([[0.05, 0.0, 0.4]])
    m, _, _ = s.sample(h, base, _quat_rpy(0, 0, 0)[None])
    x = torch.linspace(-1.0, 1.0, 26)
    expect = 0.1 * torch.floor((0.05 + x) / 0.3) - 0.4
    assert torch.allclose(m[0, :, 5, 2], expect, atol=1e-6)
    assert len(torch.unique(torch.round(m[0, ..., 2] * 1000))) == len(
        torch.unique(torch.round(expect * 1000))
    )


@pytest.mark.parametrize("full", [True, False])
def test_base_frame_round_trip_under_roll_pitch(full: bool):
    s = _sampler(full)
    h = lambda xy: 0.2 * torch.sin(xy[..., 0]) + 0.1 * xy[..., 1]  # noqa: E731
    base = torch.tensor([[0.3, -0.2, 0.5]])
    q = _quat_rpy(0.2, -0.3, 0.7)[None]
    m, xy_w, heights = s.sample(h, base, q)
    qq = q if full else torch.tensor([[0.0, 0.0, math.sin(0.35), math.cos(0.35)]])
    p_w = quat_rotate(qq[:, None, None, :], m) + base[:, None, None, :]
    assert torch.allclose(p_w[..., :2], xy_w, atol=1e-5)
    assert torch.allclose(p_w[..., 2], heights, atol=1e-5)
    assert torch.allclose(heights, h(xy_w))
    if not full:
        assert torch.allclose(m[0, ..., :2], s.offsets, atol=1e-5)
    else:
        # Tilted: the x channel is no longer the grid coordinate.
        assert not torch.allclose(m[0, ..., :2], s.offsets, atol=1e-3)


def test_quaternion_helpers():
    q = _quat_rpy(0.1, 0.2, -2.5)
    assert abs(float(yaw_from_quat(q)) + 2.5) < 1e-5
    v = torch.tensor([0.3, -1.0, 2.0])
    assert torch.allclose(quat_rotate_inverse(q, quat_rotate(q, v)), v, atol=1e-6)


def test_invalid_shape_raises():
    with pytest.raises(ValueError, match="rows and cols"):
        ElevationMapSampler(rows=1, cols=16, length_x=2.0, length_y=1.2)
