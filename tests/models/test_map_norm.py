"""The paper's map normalisation: x/1.25, y/0.75, clamp(z, -0.8, 0.8)/0.6."""

import torch

from deltaloco.models.map_norm import normalize_map, normalize_xyz


def test_values():
    raw = torch.tensor([[1.25, 0.75, 0.3], [-1.0, -0.6, 2.0], [0.5, 0.3, -5.0], [0.0, 0.0, 0.8]])
    expected = torch.tensor(
        [[1.0, 1.0, 0.5], [-0.8, -0.8, 0.8 / 0.6], [0.4, 0.4, -0.8 / 0.6], [0, 0, 0.8 / 0.6]]
    )
    torch.testing.assert_close(normalize_xyz(raw), expected)


def test_map_shape_kept_and_input_untouched():
    m = torch.randn(2, 26, 16, 3)
    before = m.clone()
    out = normalize_map(m)
    assert out.shape == m.shape
    torch.testing.assert_close(m, before)
    torch.testing.assert_close(out[..., 0], m[..., 0] / 1.25)
