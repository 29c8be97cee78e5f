"""Encoder FLOPs counted by torch match the paper's Table III."""

import json

import pytest
from torch.utils.flop_counter import FlopCounterMode

from deltaloco.flops import build_encoder, count_flops, example_inputs, main, named_map, parse_map


@pytest.mark.parametrize(
    "encoder,map_name,paper",
    [("delta", "std", 4.496), ("delta", "high", 4.496), ("ame", "std", 27.570), ("ame", "high", 67.910)],
)
def test_paper_values(encoder, map_name, paper):
    spec = named_map(map_name)
    assert count_flops(build_encoder(encoder, spec), spec) / 1e6 == pytest.approx(paper, rel=0.01)


def test_delta_breakdown_exact_and_resolution_free():
    std, high = named_map("std"), named_map("high")
    enc = build_encoder("delta", std)
    assert count_flops(enc, std) == count_flops(build_encoder("delta", high), high) == 4_496_064
    proprio, elevation = example_inputs(std)
    with FlopCounterMode(display=False) as counter:
        enc(proprio, elevation)
    per_module = {k: sum(v.values()) for k, v in counter.get_flop_counts().items()}
    n = 32  # N_h * K sampling points
    assert per_module["DeltaEncoder.query"] == 2 * 48 * 64
    # Shared scout MLP 9 -> 64 -> 61: 3 scout patches + 2 token patches per point.
    assert per_module["DeltaEncoder.scout"] == 5 * n * 2 * (9 * 64 + 64 * 61)
    # Final layer: f_c 9->64->61, f_ctx 72->61, P_ctx 61->61, f_g 122->1.
    assert per_module["DeltaEncoder.final"] == n * 2 * (9 * 64 + 64 * 61 + 72 * 61 + 61 * 61 + 122)
    for i in range(3):
        layer = f"DeltaEncoder.layers.{i}"
        assert per_module[f"{layer}.offset"] == 2 * 64 * 64
        assert per_module[f"{layer}.refine"] == n * 2 * (128 * 64 + 64 * 2)
        assert per_module[f"{layer}.out"] == 2 * 64 * 64
        assert per_module[f"{layer}.ffn"] == 2 * 2 * 64 * 256
    # The only batched matmuls: head-specific K and V (64 -> 16 per token) and q.k, a.v (32 points x 16).
    bmm = {str(op): f for op, f in counter.get_flop_counts()["DeltaEncoder"].items()}["aten.bmm"]
    assert bmm == 3 * (2 * 2 * n * 64 * 16 + 2 * 2 * n * 16)


def test_ame_exact():
    for name, cells, extra in (("std", 416, 0), ("high", 1025, 0)):
        spec = named_map(name)
        per_cell = 2 * (25 * 16 + 25 * 16 * 61 + 2 * 64 * 64 + 2 * 64)
        assert (
            count_flops(build_encoder("ame", spec), spec)
            == cells * per_cell + 2 * (48 * 64 + 64 * 64) + extra
        )


def test_mlp_counts_only_matmuls():
    spec = named_map("std")
    assert count_flops(build_encoder("mlp", spec), spec) == 2 * (26 * 16 * 3 * 256 + 256 * 128 + 128 * 64)


def test_cli_json(capsys):
    main(["--format", "json", "--map", "10x8", "--encoders", "delta", "mlp"])
    rows = json.loads(capsys.readouterr().out)
    maps = ("26x16", "41x25", "10x8")
    assert [(r["encoder"], r["map"]) for r in rows] == [(e, m) for e in ("delta", "mlp") for m in maps]
    assert all(set(r) == {"encoder", "map", "mflops"} for r in rows)


def test_bad_names():
    with pytest.raises(ValueError, match="valid values"):
        build_encoder("transformer", named_map("std"))
    with pytest.raises(ValueError, match="valid values"):
        named_map("huge")
    with pytest.raises(ValueError, match="ROWSxCOLS"):
        parse_map("26-16")
    assert parse_map("81x49").tag == "81x49"
    with pytest.raises(SystemExit):
        main(["--encoders", "transformer"])
