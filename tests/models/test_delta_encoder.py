"""DELTA's sampling geometry, attention and ablations."""

import pytest
import torch

from deltaloco.models import AmeEncoder, DeltaEncoder
from deltaloco.models.delta import base_grid_shape

GEO = dict(map_rows=26, map_cols=16, map_length_x=2.0, map_length_y=1.2)


def inputs(batch=4, seed=0, rows=26, cols=16):
    gen = torch.Generator().manual_seed(seed)
    xs = torch.linspace(-1.0, 1.0, rows)
    ys = torch.linspace(-0.6, 0.6, cols)
    gx, gy = torch.meshgrid(xs, ys, indexing="ij")
    z = 0.3 * torch.randn(batch, rows, cols, generator=gen)
    return torch.randn(batch, 48, generator=gen), torch.stack((gx.expand_as(z), gy.expand_as(z), z), -1)


def randomise_offset_heads(enc: DeltaEncoder, scale: float = 3.0) -> None:
    """The offset heads start at zero (base grid); give them weights so locations move."""
    gen = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for layer in enc.layers:
            for head in (layer.offset, None if layer.refine is None else layer.refine[-1]):
                if head is not None:
                    head.weight.copy_(torch.randn(head.weight.shape, generator=gen) * scale)


def test_bound_and_reference_buffer():
    enc = DeltaEncoder(**GEO)
    torch.testing.assert_close(enc.bound, torch.tensor([1.0 - 0.32, 0.6 - 0.32]))
    assert "reference" in dict(enc.named_buffers()) and "reference" not in dict(enc.named_parameters())
    torch.testing.assert_close(DeltaEncoder(**GEO).reference, enc.reference)  # deterministic
    assert not torch.equal(DeltaEncoder(**GEO, reference_seed=1).reference, enc.reference)
    assert base_grid_shape(32, 0.68 / 0.28) == (8, 4)


def test_locations_stay_within_bound_and_attention_normalised():
    torch.manual_seed(0)
    enc = DeltaEncoder(**GEO)
    randomise_offset_heads(enc, scale=50.0)  # push hard against the bound
    p, m = inputs()
    _, info = enc.forward_with_info(p, m)
    for key in ("sampling_locations", "scout_locations", "refined_references"):
        assert info[key].shape == (4, 3, 4, 8, 2)
    for key in ("sampling_locations", "scout_locations"):
        assert (info[key].abs() < enc.bound).all()
    torch.testing.assert_close(info["sampling_locations"], enc.bound_locations(info["refined_references"]))
    assert info["attention"].shape == (4, 3, 4, 8)
    torch.testing.assert_close(info["attention"].sum(-1), torch.ones(4, 3, 4))


def test_deformable_locations_depend_on_input_and_learn():
    torch.manual_seed(0)
    enc = DeltaEncoder(**GEO)
    p, m = inputs()
    emb, info = enc.forward_with_info(p, m)
    # Zero-initialised offset heads: every layer starts at the base grid ...
    base = enc.bound_locations(enc.reference).expand(4, 3, 4, 8, 2)
    torch.testing.assert_close(info["sampling_locations"], base)
    # ... yet the offset heads get gradients through the bilinear sampling.
    emb.square().mean().backward()
    assert enc.layers[0].offset.weight.grad.abs().sum() > 0
    assert enc.layers[0].refine[-1].weight.grad.abs().sum() > 0
    randomise_offset_heads(enc)
    loc_a = enc.forward_with_info(*inputs(seed=0))[1]["sampling_locations"]
    loc_b = enc.forward_with_info(*inputs(seed=1))[1]["sampling_locations"]
    assert (loc_a - loc_b).abs().max() > 1e-3


def test_fixed_sampling_locations_do_not_depend_on_input():
    enc = DeltaEncoder(**GEO, deformable=False, scout_refinement=False)
    assert all(layer.offset is None and layer.refine is None for layer in enc.layers)
    _, info_a = enc.forward_with_info(*inputs(seed=0))
    _, info_b = enc.forward_with_info(*inputs(seed=1))
    base = enc.bound_locations(enc.reference).expand(4, 3, 4, 8, 2)
    torch.testing.assert_close(info_a["sampling_locations"], base)
    torch.testing.assert_close(info_b["sampling_locations"], base)
    with pytest.raises(ValueError, match="scout_refinement must be False"):
        DeltaEncoder(**GEO, deformable=False)


def test_no_scout_samples_at_query_offset_locations():
    torch.manual_seed(0)
    enc = DeltaEncoder(**GEO, scout_refinement=False)
    assert all(layer.refine is None and layer.offset is not None for layer in enc.layers)
    randomise_offset_heads(enc)
    _, info = enc.forward_with_info(*inputs())
    torch.testing.assert_close(info["scout_locations"], info["sampling_locations"])


def test_final_layer_encoders():
    full = DeltaEncoder(**GEO)
    plain = DeltaEncoder(**GEO, adaptive_patch=False)
    assert full.final.centre_index.tolist() == [30, 31, 32, 39, 40, 41, 48, 49, 50]
    assert len(full.final.context_index) == 72
    assert plain.final.net[0].in_features == 81 and not hasattr(plain.final, "f_g")


def test_map_must_fit_largest_patch():
    with pytest.raises(ValueError, match="does not fit"):
        DeltaEncoder(map_rows=10, map_cols=10, map_length_x=2.0, map_length_y=0.6)
    with pytest.raises(ValueError, match="divisible by num_heads"):
        DeltaEncoder(**GEO, num_heads=5)


def test_ame_attention_over_all_cells():
    enc = AmeEncoder(**GEO)
    emb, info = enc.forward_with_info(*inputs(batch=2))
    assert emb.shape == (2, 64) and info["attention"].shape == (2, 16, 26 * 16)
    torch.testing.assert_close(info["attention"].sum(-1), torch.ones(2, 16))


def test_delta_exports_to_onnx(tmp_path):
    ort = pytest.importorskip("onnxruntime")
    torch.manual_seed(0)
    enc = DeltaEncoder(**GEO).eval()
    randomise_offset_heads(enc, scale=0.3)
    p, m = inputs(batch=3)
    path = tmp_path / "delta.onnx"
    torch.onnx.export(enc, (p, m), str(path), opset_version=17, dynamo=False, input_names=["p", "m"])
    out = ort.InferenceSession(str(path)).run(None, {"p": p.numpy(), "m": m.numpy()})[0]
    torch.testing.assert_close(torch.from_numpy(out), enc(p, m).detach(), atol=1e-4, rtol=1e-4)


def test_heads_attend_only_their_own_points():
    torch.manual_seed(0)
    layer = DeltaEncoder(**GEO).layers[0]
    query, tokens = torch.randn(2, 64), torch.randn(2, 4, 8, 64)
    _, attn = layer.attend(query, tokens)
    changed = tokens.clone()
    changed[:, 1] += torch.randn(2, 8, 64)
    _, attn_changed = layer.attend(query, changed)
    torch.testing.assert_close(attn_changed[:, [0, 2, 3]], attn[:, [0, 2, 3]])
    assert (attn_changed[:, 1] - attn[:, 1]).abs().max() > 1e-4


def test_adaptive_patch_follows_the_gated_equation():
    torch.manual_seed(0)
    final = DeltaEncoder(**GEO).final
    patch = torch.randn(2, 5, 81, 3)
    rel = (patch[..., 2] - patch[..., 40:41, 2]).reshape(2, 5, 9, 9)
    c = final.f_c(rel[..., 3:6, 3:6].reshape(2, 5, 9))
    mask = torch.ones(9, 9, dtype=torch.bool)
    mask[3:6, 3:6] = False
    u = final.f_ctx(rel[..., mask])
    eta = torch.sigmoid(final.f_g(torch.cat((c, u), -1)))
    expected = torch.cat((c + eta * final.p_ctx(u), patch[:, :, 40]), -1)
    torch.testing.assert_close(final(patch[..., 2], patch[:, :, 40]), expected)
