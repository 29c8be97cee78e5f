"""``python -m deltaloco.bench plot``: PNGs from the benchmark JSONs; clear errors on bad input."""

import json

import pytest

from deltaloco.bench.__main__ import main as bench_main


def test_plots_written_from_json_rows_with_and_without_measurements(tmp_path):
    enc = [
        {"encoder": e, "map": m, "batch": 8, "samples_per_s": v, "device": "cpu", "commit": "abc"}
        for e, m, v in [("ame", "26x16", 10.0), ("ame", "41x25", 5.0), ("delta", "26x16", 9.0)]
    ]
    env = [
        {"num_envs": 2, "map": "26x16", "cuda_graph": "off", "device": "cpu", "commit": "abc",
         "env_steps_per_s": 50.0, "physics_steps_per_s": 70.0},
        {"num_envs": 4, "map": "26x16", "cuda_graph": "step", "device": "cpu", "commit": "abc",
         "env_steps_per_s": None, "error": "needs a cuda device"},
    ]  # fmt: skip
    (tmp_path / "encoders.json").write_text(json.dumps(enc))
    (tmp_path / "env.json").write_text(json.dumps(env))
    bench_main(["plot", "--dir", str(tmp_path)])
    for name in ("encoders.png", "env.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_errors_name_the_problem(tmp_path):
    with pytest.raises(SystemExit, match="does not exist"):
        bench_main(["plot", "--dir", str(tmp_path / "missing")])
    with pytest.raises(SystemExit, match="no encoders.json or env.json"):
        bench_main(["plot", "--dir", str(tmp_path)])
