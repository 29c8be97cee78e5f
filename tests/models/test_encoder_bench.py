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
