"""The fused (warp) patch sampler against the grid_sample reference: the op itself, and every DELTA
variant with ``sampler=fused`` against ``sampler=reference`` (outputs, info and gradients)."""

import copy
import functools

import pytest
import torch
from equivalence import assert_same_function
from test_delta_encoder import randomise_offset_heads

from deltaloco import flops
from deltaloco.config import resolve_execution
from deltaloco.flops import count_flops
from deltaloco.models.common import instantiate_encoder
from deltaloco.models.delta import KV_ROW_BLOCKS, SAMPLERS, DeltaEncoder, kv_row_blocks
from deltaloco.models.fused_sampling import fused_patch_inputs
from deltaloco.models.patch_sampling import (
    centre_relative,
    channels_first,
    patch_offsets,
    sample_patch_inputs,
)

LX, LY = 2.0, 1.2
GEO = dict(map_rows=26, map_cols=16, map_length_x=LX, map_length_y=LY)
VARIANTS = ["delta", "delta_no_scout", "delta_no_adaptive_patch", "delta_fixed_sampling"]
named_map = functools.cache(flops.named_map)  # composing configs takes a second each


@functools.cache
def _encoder_config(name):
    return flops.encoder_config(name)


def encoder_config(name):
    return copy.deepcopy(_encoder_config(name))


def random_centres(b, n, gen, dtype):
    """Centres inside, near and beyond the border (up to 20 % past it), plus exact border points."""
    c = (torch.rand(b, n, 2, generator=gen, dtype=dtype) * 2.4 - 1.2) * torch.tensor(
        [LX / 2, LY / 2], dtype=dtype
    )
    c[0, 0] = torch.tensor([LX / 2, LY / 2], dtype=dtype)
    c[0, 1] = torch.tensor([-LX / 2, 0.1], dtype=dtype)
    c[0, 2] = torch.tensor([0.0, 0.0], dtype=dtype)
    return c


def sample_both(m_cf, centres, offsets, relative, layout):
    """(reference, fused) outputs and centre gradients of one random linear functional of them."""
    gen = torch.Generator().manual_seed(7)
    b, n, q = centres.shape[0], centres.shape[1], offsets.shape[0]
    w_z = torch.randn(b, n, q, generator=gen, dtype=centres.dtype)
    w_xyz = torch.randn(b, n, m_cf.shape[1], generator=gen, dtype=centres.dtype)
    results = []
    for fused in (False, True):
        c = centres.clone().requires_grad_(True)
        if fused:
            grid = m_cf if layout == "channels_first" else m_cf.permute(0, 2, 3, 1).contiguous()
            z, xyz = fused_patch_inputs(grid, c, offsets, LX, LY, layout=layout, relative=relative)
        else:
            z, xyz = sample_patch_inputs(m_cf, c, offsets, LX, LY)
            z = centre_relative(z) if relative else z
        ((z * w_z).sum() + (xyz * w_xyz).sum()).backward()
        results.append((z.detach(), xyz.detach(), c.grad))
    return results


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-12), (torch.float32, 1e-5)])
@pytest.mark.parametrize("shape", [(26, 16), (41, 25), (5, 3)])
@pytest.mark.parametrize("size", [3, 9])
@pytest.mark.parametrize("relative", [False, True])
@pytest.mark.parametrize("layout", ["channels_first", "channels_last"])
def test_op_matches_grid_sample_in_value_and_centre_gradient(dtype, tol, shape, size, relative, layout):
    gen = torch.Generator().manual_seed(sum(shape) + size)
    m_cf = channels_first(torch.randn(3, *shape, 3, generator=gen, dtype=dtype))
    centres = random_centres(3, 11, gen, dtype)
    offsets = patch_offsets(size, 0.08, dtype=dtype)
    (z_r, xyz_r, g_r), (z_f, xyz_f, g_f) = sample_both(m_cf, centres, offsets, relative, layout)
    assert z_f.shape == (3, 11, size * size) and xyz_f.shape == (3, 11, 3) and z_f.dtype == dtype
    torch.testing.assert_close(z_f, z_r, rtol=0, atol=tol)
    torch.testing.assert_close(xyz_f, xyz_r, rtol=0, atol=tol)
    # gradients are sums of O(10) slopes [1/m] over the patch: compare relative to their size
    scale = float(g_r.abs().max())
    assert scale > 1.0
    torch.testing.assert_close(g_f, g_r, rtol=0, atol=tol * scale)


def test_clamped_coordinates_get_no_gradient_like_grid_sample():
    m_cf = channels_first(torch.randn(1, 26, 16, 3, generator=torch.Generator().manual_seed(1)))
    # beyond the +x border (x clamped at every patch point), inside along y; then beyond both
    centres = torch.tensor([[[1.5, 0.1], [1.5, 0.9]]])
    (_, _, g_r), (_, _, g_f) = sample_both(m_cf, centres, patch_offsets(3, 0.08), True, "channels_first")
    assert g_r[0, 0, 0] == 0 and g_f[0, 0, 0] == 0 and g_r[0, 0, 1] != 0
    torch.testing.assert_close(g_f, g_r)
    assert (g_f[0, 1] == 0).all() and (g_r[0, 1] == 0).all()


def test_output_order_is_the_offsets_order():
    gen = torch.Generator().manual_seed(0)
    m = torch.randn(2, 26, 16, 3, generator=gen)
    centres = (torch.rand(2, 5, 2, generator=gen) - 0.5) * 0.5
    offsets = patch_offsets(9, 0.08)
    order = torch.randperm(81, generator=gen)
    plain, _ = fused_patch_inputs(m, centres, offsets, LX, LY, layout="channels_last", relative=True)
    permuted, _ = fused_patch_inputs(
        m, centres, offsets[order], LX, LY, layout="channels_last", relative=True
    )
    torch.testing.assert_close(permuted, plain[..., order], rtol=0, atol=0)
    assert (plain[..., 40] == 0).all()  # the centre minus itself


def test_no_gradient_to_the_map_is_refused_loudly():
    m = channels_first(torch.randn(1, 26, 16, 3)).requires_grad_(True)
    centres = torch.zeros(1, 2, 2, requires_grad=True)
    with pytest.raises(ValueError, match="no gradient w.r.t. the map"):
        fused_patch_inputs(m, centres, patch_offsets(3, 0.08), LX, LY)
    with torch.no_grad():  # inference on such a map is fine
        fused_patch_inputs(m, centres, patch_offsets(3, 0.08), LX, LY)
    with pytest.raises(ValueError, match="valid values: \\['channels_first', 'channels_last'\\]"):
        fused_patch_inputs(m.detach(), centres, patch_offsets(3, 0.08), LX, LY, layout="nhwc")


def test_custom_op_passes_torch_library_checks():
    gen = torch.Generator().manual_seed(2)
    m = torch.randn(2, 26, 16, 3, generator=gen)
    centres = (torch.rand(2, 4, 2, generator=gen) - 0.5).requires_grad_(True)
    for relative in (False, True):
        torch.library.opcheck(
            torch.ops.deltaloco.patch_inputs, (m, centres, patch_offsets(3, 0.08), LX, LY, relative)
        )


def test_op_under_torch_compile_gives_the_same_outputs_and_gradients():
    gen = torch.Generator().manual_seed(3)
    m = torch.randn(4, 26, 16, 3, generator=gen)
    offsets = patch_offsets(9, 0.08)

    def f(centres):
        z, xyz = fused_patch_inputs(m, centres, offsets, LX, LY, layout="channels_last", relative=True)
        return torch.tanh(z).sum() + (xyz * xyz).sum()

    centres = (torch.rand(4, 6, 2, generator=gen) - 0.5) * 0.6
    eager_c = centres.clone().requires_grad_(True)
    eager = f(eager_c)
    eager.backward()
    compiled_c = centres.clone().requires_grad_(True)
    compiled = torch.compile(f, backend="aot_eager", fullgraph=True)(compiled_c)
    compiled.backward()
    torch.testing.assert_close(compiled, eager)
    torch.testing.assert_close(compiled_c.grad, eager_c.grad)


def fresh_inputs(spec, batch, seed):
    """Random proprioception and a rough, non-zero random map over the regular grid."""
    gen = torch.Generator().manual_seed(seed)
    xs = torch.linspace(-spec.length_x / 2, spec.length_x / 2, spec.rows)
    ys = torch.linspace(-spec.length_y / 2, spec.length_y / 2, spec.cols)
    gx, gy = torch.meshgrid(xs, ys, indexing="ij")
    z = 0.3 * torch.randn(batch, spec.rows, spec.cols, generator=gen) + 0.1
    m = torch.stack((gx.expand_as(z), gy.expand_as(z), z), dim=-1)
    return torch.randn(batch, 48, generator=gen), m


def encoder_pair(name, spec, seed=0):
    torch.manual_seed(seed)
    ref = instantiate_encoder(encoder_config(name), spec)
    assert ref.sampler == "auto"  # the config's default: the reference on the CPU
    ref.sampler = "reference"
    randomise_offset_heads(ref, scale=1.0)  # locations move (and clamp against the bound)
    fused = copy.deepcopy(ref)
    fused.sampler = "fused"
    return ref, fused


def _forward_backward(enc, proprio, elevation_map, weights):
    """Embedding, info and the gradients of a PPO-like loss w.r.t. every parameter and the raw references."""
    raw = enc.reference.detach().clone().requires_grad_(True)  # the raw references / offsets
    enc.reference = raw
    emb, info = enc.forward_with_info(proprio, elevation_map)
    # a per-sample mean like PPO's losses (gradients O(0.1))
    loss = (emb * weights).mean() + info["sampling_locations"].square().mean()
    names = [k for k, _ in enc.named_parameters()]
    grads = torch.autograd.grad(loss, [p for _, p in enc.named_parameters()] + [raw])
    return {"embedding": emb.detach(), **info, **dict(zip([*names, "reference"], grads))}


@pytest.mark.parametrize("map_name", ["std", "high"])
@pytest.mark.parametrize("name", VARIANTS)
def test_fused_delta_equals_reference_in_outputs_and_every_gradient(name, map_name):
    """The same function: equal to 1e-10 in float64. In float32 the fused path is as close to the float64
    truth as the reference is: on these rough maps with moving locations the float32 reference itself is
    up to ~1e-4 (embedding) / ~4e-3 (gradients) off its float64 value, so two float32 implementations agree
    only as far as their summation orders do (docs/encoders.md)."""
    spec = named_map(map_name)
    ref, fused = encoder_pair(name, spec)
    assert ref.sampler == "reference" and fused.sampler == "fused"
    proprio, elevation_map = fresh_inputs(spec, batch=6, seed=11)
    weights = torch.randn(6, 64, generator=torch.Generator().manual_seed(5))
    out = {}
    for tag, enc in (("ref", ref), ("fused", fused)):
        out[tag] = _forward_backward(copy.deepcopy(enc), proprio, elevation_map, weights)
        d = torch.float64
        out[tag + "64"] = _forward_backward(
            copy.deepcopy(enc).to(d), proprio.to(d), elevation_map.to(d), weights.to(d)
        )
    assert float(out["ref"]["embedding"].std()) > 0.1
    assert len(out["ref"]) > 25 and out["ref"].keys() == out["fused"].keys()
    assert float(out["ref"]["reference"].abs().max()) > 1e-3  # the sampling offsets really get gradients
    assert_same_function(out["ref"], out["ref64"], out["fused"], out["fused64"])


@pytest.mark.parametrize("batch", [64, 3, 1])  # B*K rows in 64 row blocks per head, in 8 (3 x 8 = 24, 8)
def test_fused_attention_step_equals_the_reference_in_float32(batch):
    """The attention step alone (no sampling between layers to amplify rounding): < 1e-5 in float32, for
    batches whose rows split into the most and into few row blocks."""
    torch.manual_seed(3)
    enc = DeltaEncoder(**GEO)
    layer = enc.layers[0]
    query = torch.randn(batch, 64, requires_grad=True)
    tokens = torch.randn(batch, 4, 8, 64, requires_grad=True)
    got, want = layer.attend_fused(query, tokens), layer.attend(query, tokens)
    for g, w in zip(got, want):
        assert float((g - w).abs().max()) < 1e-5
    params = [query, tokens, *layer.parameters()]
    loss_w = lambda out: out[0].square().sum() + out[1].square().sum()  # noqa: E731
    g_got = torch.autograd.grad(loss_w(got), params, allow_unused=True)
    g_want = torch.autograd.grad(loss_w(want), params, allow_unused=True)
    pairs = [(a, b) for a, b in zip(g_got, g_want) if b is not None]
    assert len(pairs) > 8
    for a, b in pairs:  # parameter gradients sum over the batch: relative
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("name", VARIANTS)
def test_sampler_keeps_parameters_buffers_checkpoints_and_flops(name):
    spec = named_map("std")
    ref, fused = encoder_pair(name, spec)
    assert [k for k, _ in ref.named_parameters()] == [k for k, _ in fused.named_parameters()]
    assert [k for k, _ in ref.named_buffers()] == [k for k, _ in fused.named_buffers()]
    state = fused.state_dict()
    assert list(state) == list(ref.state_dict())
    cfg = encoder_config(name)
    cfg.sampler = "fused"
    built = instantiate_encoder(cfg, spec)
    built.load_state_dict(ref.state_dict(), strict=True)  # a reference checkpoint loads into fused
    ref.load_state_dict(state, strict=True)
    assert count_flops(fused, spec) == count_flops(ref, spec)


def test_delta_flops_stay_the_papers_under_the_fused_sampler():
    from torch.utils.flop_counter import FlopCounterMode

    per_module = {}
    for sampler in ("reference", "fused"):
        enc = DeltaEncoder(**GEO, sampler=sampler)
        assert count_flops(enc, named_map("std")) == 4_496_064
        proprio, elevation_map = fresh_inputs(named_map("std"), batch=1, seed=0)
        with torch.no_grad(), FlopCounterMode(display=False) as counter:
            enc(proprio, elevation_map)
        per_module[sampler] = {k: sum(v.values()) for k, v in counter.get_flop_counts().items()}
    ref, fused = per_module["reference"], per_module["fused"]
    # The fused attention computes the scores q.k and the context a.v as multiply-sums, which the counter
    # does not see (2,048 FLOPs per layer, docs/encoders.md); every other product is the same, per module.
    assert ref["Global"] - fused["Global"] == 2_048 * 3
    assert ref["DeltaEncoder"] - fused["DeltaEncoder"] == 2_048 * 3
    assert {k: v for k, v in ref.items() if k not in ("Global", "DeltaEncoder")} == {
        k: v for k, v in fused.items() if k not in ("Global", "DeltaEncoder")
    }


def test_sampler_is_validated_and_export_copies_use_the_reference():
    with pytest.raises(
        ValueError, match=r"unknown sampler 'warp'; valid values: \['auto', 'fused', 'reference'\]"
    ):
        DeltaEncoder(**GEO, sampler="warp")
    enc = DeltaEncoder(**GEO, sampler="fused")
    with pytest.raises(ValueError, match="valid values"):
        enc.sampler = "triton"
    assert enc.sampler == "fused"
    exported = enc.for_export()
    assert exported.sampler == "reference" and enc.sampler == "fused" and exported is not enc
    assert sorted(SAMPLERS) == ["fused", "reference"]


def test_auto_sampler_is_the_reference_on_the_cpu_and_fused_on_cuda():
    torch.manual_seed(0)
    auto = DeltaEncoder(**GEO, num_layers=2)
    assert auto.sampler == "auto"
    ref = copy.deepcopy(auto)
    ref.sampler = "reference"
    proprio, elevation_map = fresh_inputs(named_map("std"), batch=3, seed=5)
    # on the CPU: the reference path itself, bit for bit
    torch.testing.assert_close(auto(proprio, elevation_map), ref(proprio, elevation_map), rtol=0, atol=0)
    assert [resolve_execution("auto", d) for d in ("cpu", "cuda", torch.device("cuda", 1))] == [
        "reference",
        "fused",
        "fused",
    ]
    assert (
        resolve_execution("reference", "cuda") == "reference" and resolve_execution("fused", "cpu") == "fused"
    )
    assert auto.for_export().sampler == "reference"


@pytest.mark.parametrize("dynamic", [False, True])
def test_fused_sampler_traces_under_compile(dynamic):
    # dynamic=True: the batch is symbolic, as torch.compile makes it once a second batch size comes (the
    # rollout's and the update's); fullgraph=True fails on any graph break (math.gcd of the batch was one)
    torch.manual_seed(0)
    ref = DeltaEncoder(**GEO, num_layers=2)  # two layers: a scout layer and the adaptive final one
    randomise_offset_heads(ref, scale=1.0)
    fused = copy.deepcopy(ref)
    fused.sampler = "fused"
    compiled = torch.compile(fused, backend="aot_eager", fullgraph=True, dynamic=dynamic)
    for batch in (3, 8) if dynamic else (3,):
        proprio, elevation_map = fresh_inputs(named_map("std"), batch=batch, seed=4)
        got = compiled(proprio, elevation_map)
        assert (got - ref(proprio, elevation_map)).abs().max() < 1e-5
        # gradients against the eager fused path (the same sums; at batch 8 float32 rounding alone puts
        # both 4e-5 from the float64 gradient of up to 50, which the equivalence tests above bound)
        eager = fused(proprio, elevation_map)
        grads = torch.autograd.grad(got.square().sum(), list(fused.parameters()))
        want = torch.autograd.grad(eager.square().sum(), list(fused.parameters()))
        assert max(float((a - b).abs().max()) for a, b in zip(grads, want)) < 1e-5


def test_kv_row_blocks_is_the_largest_power_of_two_divisor_up_to_the_bound():
    assert [kv_row_blocks(r) for r in (1, 3, 8, 24, 64, 96, 196_608)] == [1, 1, 8, 8, 64, 32, KV_ROW_BLOCKS]


def test_expanded_upstream_gradients_and_centres_are_read_through_their_strides():
    gen = torch.Generator().manual_seed(6)
    m = torch.randn(2, 26, 16, 3, generator=gen)
    offsets = patch_offsets(3, 0.08)
    grads = []
    for fused in (False, True):
        c = (torch.rand(2, 5, 2, generator=torch.Generator().manual_seed(1)) - 0.5).requires_grad_(True)
        if fused:
            z, xyz = fused_patch_inputs(m, c, offsets, LX, LY, layout="channels_last")
        else:
            z, xyz = sample_patch_inputs(channels_first(m), c, offsets, LX, LY)
        (z.sum() + xyz[..., 0].sum()).backward()  # stride-0 gradients; one channel's unused
        grads.append(c.grad)
    torch.testing.assert_close(grads[1], grads[0], rtol=1e-5, atol=1e-4)
    shared = torch.tensor([[[0.1, -0.2]]]).expand(2, 5, 2)  # every sample at one centre (stride 0)
    z, _ = fused_patch_inputs(m, shared, offsets, LX, LY, layout="channels_last")
    ref, _ = sample_patch_inputs(channels_first(m), shared.contiguous(), offsets, LX, LY)
    torch.testing.assert_close(z, ref, rtol=0, atol=1e-6)
