"""The encoder benchmark writes its table and JSON (tiny CPU run into a temporary directory)."""

import json

import pytest

from deltaloco.bench.__main__ import main as bench_main


def test_tiny_run_writes_outputs(tmp_path):
    bench_main(
        [
            "encoders",
            "--device",
            "cpu",
            "--batch",
            "2",
            "--maps",
            "26x16",
            "--encoders",
            "ame",
            "delta",
            "--warmup",
            "1",
            "--iters",
            "1",
            "--out",
            str(tmp_path),
        ]
    )
    rows = json.loads((tmp_path / "encoders.json").read_text())
    assert [r["encoder"] for r in rows] == ["ame", "delta"]
    for r in rows:
        assert {"encoder", "map", "batch", "samples_per_s", "device", "commit"} <= set(r)
        assert r["map"] == "26x16" and r["batch"] == 2 and r["samples_per_s"] > 0
    assert rows[0]["ratio_to_ame"] == 1.0
    table = (tmp_path / "encoders.md").read_text()
    assert "| delta |" in table and "commit:" in table and "device:" in table


def test_unknown_benchmark_lists_valid_names():
    with pytest.raises(SystemExit, match="valid values: encoders, env"):
        bench_main(["nope"])


def test_out_of_memory_falls_back_to_chunks(monkeypatch):
    import torch

    from deltaloco.bench import encoders as bench
    from deltaloco.flops import parse_map

    real_step, seen = bench._step, []

    def step_that_fits_only_two(encoder, proprio, elevation_map, chunk):
        seen.append(chunk)
        if chunk > 2:
            raise torch.OutOfMemoryError("simulated: chunk too large")
        real_step(encoder, proprio, elevation_map, chunk)

    monkeypatch.setattr(bench, "_step", step_that_fits_only_two)
    rate, chunk = bench.measure(
        "mlp", parse_map("26x16"), batch=8, device=torch.device("cpu"), warmup=1, iters=1
    )
    assert chunk == 2 and seen[:3] == [8, 4, 2] and rate > 0


def test_variants_side_by_side_with_ratios_inside_one_run(tmp_path):
    from deltaloco.bench.encoders import run

    rows = run(
        encoders=["ame", "mlp"],
        maps=["26x16"],
        batch=2,
        device="cpu",
        warmup=1,
        iters=1,
        out=tmp_path,
        variants=["reference", "fused", "folded", "fused+compile"],
        compile_backend="aot_eager",  # traces and compiles without building kernels: seconds on a CPU
    )
    got = {(r["encoder"], r["variant"]): r for r in rows}
    variants = ("reference", "fused", "folded", "fused+compile")
    assert set(got) == {(e, v) for e in ("ame", "mlp") for v in variants}
    # the MLP has no execution option to switch: its "fused" is its reference measurement, not a second one
    assert got[("mlp", "fused")]["same_as"] == "reference"
    assert got[("mlp", "fused")]["samples_per_s"] == got[("mlp", "reference")]["samples_per_s"]
    assert got[("mlp", "folded")]["same_as"] == "reference"
    assert "same_as" not in got[("ame", "fused")] and "same_as" not in got[("ame", "folded")]  # attention=
    assert got[("ame", "fused+compile")]["compile_mode"] == "default"
    for r in rows:
        base = got[("ame", r["variant"])]["samples_per_s"]
        assert r["ratio_to_ame"] == pytest.approx(r["samples_per_s"] / base)
        ref = got[(r["encoder"], "reference")]["samples_per_s"]
        assert r["speedup"] == pytest.approx(r["samples_per_s"] / ref)
    table = (tmp_path / "encoders.md").read_text()
    assert "| ame | fused |" in table and "Fastest variant per encoder" in table
    assert (tmp_path / "encoders.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "encoders.json").read_text()) == rows


def test_bad_variant_and_default_output_folder():
    from deltaloco.bench.encoders import default_out, parse_variant

    assert parse_variant("fused+compile") == ("fused", True)
    assert parse_variant("folded") == ("folded", False)
    with pytest.raises(ValueError, match=r"valid values: \['reference', 'reference\+compile', 'fused'"):
        parse_variant("warp")
    out = default_out()
    assert out.parts[:2] == ("runs", "bench") and out.name.startswith("encoders-")  # never results/bench


def test_a_variant_sets_the_execution_options_that_take_its_value():
    from deltaloco.bench.encoders import VARIANT_BASES, variant_config
    from deltaloco.config import ENCODER_EXECUTION_KEYS
    from deltaloco.models import EXECUTION_OPTIONS

    assert tuple(EXECUTION_OPTIONS) == ENCODER_EXECUTION_KEYS
    assert VARIANT_BASES == ("reference", "fused", "folded")
    assert variant_config("ame", "folded").attention == "folded"
    assert variant_config("ame", "fused").attention == "fused"
    assert variant_config("delta", "fused").sampler == "fused"
    assert variant_config("delta", "folded") == variant_config("delta", "reference")  # no folded sampler
