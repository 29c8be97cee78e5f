"""AME's fast attention paths against the reference: ``fused`` (one K/V product +
scaled_dot_product_attention) and ``folded`` (no keys or values: the query folded through ``W_k``, the
weights pooling the tokens, then ``W_v``)."""

import copy

import pytest
import torch
from equivalence import assert_same_function

from deltaloco.flops import count_flops, example_inputs
from deltaloco.models import AmeEncoder
from deltaloco.models.ame import ATTENTIONS
from deltaloco.obs_layout import MapSpec

FAST = ("fused", "folded")
MAPS = [(26, 16), (41, 25)]


def _encoder(rows: int, cols: int, attention: str = "reference") -> AmeEncoder:
    torch.manual_seed(0)
    return AmeEncoder(map_rows=rows, map_cols=cols, map_length_x=2.0, map_length_y=1.2, attention=attention)


def _rough_inputs(spec: MapSpec, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
    proprio, elevation_map = example_inputs(spec, batch=batch, seed=3)
    elevation_map[..., 2] += 0.3 * torch.randn(
        elevation_map.shape[:-1], generator=torch.Generator().manual_seed(1)
    )
    return proprio, elevation_map


def _forward_backward(enc, proprio, elevation_map, weights) -> dict[str, torch.Tensor]:
    """Embedding and the gradients of a weighted sum w.r.t. every parameter and both inputs (O(1) or larger)."""
    proprio = proprio.detach().clone().requires_grad_(True)
    elevation_map = elevation_map.detach().clone().requires_grad_(True)
    emb = enc(proprio, elevation_map)
    names = [k for k, _ in enc.named_parameters()]
    grads = torch.autograd.grad((emb * weights).sum(), [*enc.parameters(), proprio, elevation_map])
    return {"embedding": emb.detach(), **dict(zip([*names, "proprio", "elevation_map"], grads))}


@pytest.mark.parametrize("rows,cols", MAPS)
@pytest.mark.parametrize("attention", FAST)
def test_fast_attention_equals_reference_in_outputs_and_every_gradient(attention, rows, cols):
    """The same function: equal to 1e-10 in float64 (outputs, every parameter's gradient, the gradients
    w.r.t. proprioception and map); in float32 no further from the float64 values than the float32
    reference is (2x its error + 2e-6, the criterion of DELTA's fused sampler)."""
    spec = MapSpec(rows, cols)
    ref = _encoder(rows, cols)
    fast = copy.deepcopy(ref)
    fast.attention = attention
    proprio, elevation_map = _rough_inputs(spec, batch=5)
    weights = torch.randn(5, 64, generator=torch.Generator().manual_seed(2))
    out = {}
    for tag, enc in (("ref", ref), ("fast", fast)):
        out[tag] = _forward_backward(enc, proprio, elevation_map, weights)
        d = torch.float64
        out[tag + "64"] = _forward_backward(
            copy.deepcopy(enc).to(d), proprio.to(d), elevation_map.to(d), weights.to(d)
        )
    assert float(out["ref"]["embedding"].std()) > 0.05
    assert len(out["ref"]) == len(list(ref.parameters())) + 3 and out["ref"].keys() == out["fast"].keys()
    assert float(out["ref64"]["elevation_map"].abs().max()) > 1e-3  # the map really gets a gradient
    assert_same_function(out["ref"], out["ref64"], out["fast"], out["fast64"])
    # the analysis path (attention weights) is the reference in both
    torch.testing.assert_close(
        fast.forward_with_info(proprio, elevation_map)[1]["attention"],
        ref.forward_with_info(proprio, elevation_map)[1]["attention"],
        rtol=0,
        atol=0,
    )


def saved_bytes(encoder: AmeEncoder, proprio: torch.Tensor, elevation_map: torch.Tensor) -> list[int]:
    """Sizes [bytes] of the storages one forward saves for backward (each storage once; parameters and
    the inputs left out): what the forward keeps alive until the backward."""
    skip = {t.untyped_storage().data_ptr() for t in (*encoder.parameters(), proprio, elevation_map)}
    saved: dict[int, int] = {}

    def pack(t: torch.Tensor) -> torch.Tensor:
        storage = t.untyped_storage()
        if storage.data_ptr() not in skip:
            saved[storage.data_ptr()] = storage.nbytes()
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        encoder(proprio, elevation_map)
    return list(saved.values())


def test_folded_attention_saves_no_keys_or_values_for_backward():
    """Per 41x25 cell the reference saves 243 floats: the CNN's 35 (the normalised map 3, both
    activations 16 + 16), the token 64, its key 64 and value 64 (as the einsums' head-major copies) and
    16 attention weights. The folded path saves neither keys nor values: 115 per cell, plus per sample a
    few (N_h, D) = 1,024-float tensors (the folded query, the pooled tokens): 48 % of the reference at
    41x25 (measured 480,396 / 997,004 bytes per sample on torch 2.13), asserted <= 50 %. Exactly one
    saved tensor is as large as the tokens: the tokens themselves."""
    rows, cols, batch = 41, 25, 4
    cell_floats = batch * rows * cols
    proprio, elevation_map = _rough_inputs(MapSpec(rows, cols), batch=batch)
    ref = saved_bytes(_encoder(rows, cols), proprio, elevation_map)
    folded = saved_bytes(_encoder(rows, cols, "folded"), proprio, elevation_map)
    token_bytes = 4 * cell_floats * 64  # float32
    assert sum(b >= token_bytes for b in ref) == 3  # tokens, keys, values
    assert sum(folded) <= 0.5 * sum(ref), (sum(folded), sum(ref))
    assert sorted(b for b in folded if b >= token_bytes) == [token_bytes]


def test_attention_option_keeps_parameters_and_is_validated():
    geo = dict(map_rows=26, map_cols=16, map_length_x=2.0, map_length_y=1.2)
    ref = AmeEncoder(**geo)
    for attention in FAST:
        fast = AmeEncoder(**geo, attention=attention)
        assert list(ref.state_dict()) == list(fast.state_dict())
        fast.load_state_dict(ref.state_dict(), strict=True)
        exported = fast.for_export()
        assert exported.attention == "reference" and fast.attention == attention
    with pytest.raises(
        ValueError, match=r"unknown attention 'flash'; valid values: \['folded', 'fused', 'reference'\]"
    ):
        AmeEncoder(**geo, attention="flash")
    with pytest.raises(ValueError, match="unknown attention 'flash'"):
        ref.attention = "flash"
    assert ref.attention == "reference"


@pytest.mark.parametrize("rows,cols,flops", [(26, 16, 27_570_176), (41, 25, 67_910_336)])
def test_flops_count_the_reference_whatever_the_attention(rows, cols, flops):
    spec = MapSpec(rows, cols)
    for attention in ATTENTIONS:
        assert count_flops(_encoder(rows, cols, attention), spec) == flops, attention
