"""``python -m deltaloco.bench env`` on the CPU: the file formats, in-process and isolated per setting."""

import json

import pytest

from deltaloco.bench.__main__ import main as bench_main

TINY = [
    "terrain.grid.stages=[1,10]",
    "terrain.grid.tile_length=3.0",
    "terrain.grid.tile_width=2.0",
    "terrain.grid.border=0.5",
    "terrain.resolution=0.05",
]


@pytest.mark.parametrize("isolate", ["no", "yes"])
def test_env_bench_writes_one_row_per_setting(tmp_path, isolate):
    argv = ["env", "--device", "cpu", "--num-envs", "2", "3", "--map", "26x16", "--steps", "2"]
    argv += ["--cuda-graph", "off", "physics"]
    bench_main([*argv, "--warmup", "1", "--isolate", isolate, "--out", str(tmp_path), *TINY])
    rows = json.loads((tmp_path / "env.json").read_text())
    assert [(r["num_envs"], r["cuda_graph"]) for r in rows] == [
        (2, "off"),
        (2, "physics"),
        (3, "off"),
        (3, "physics"),
    ]
    for r in rows:
        assert {"num_envs", "map", "env_steps_per_s", "device", "commit"} <= set(r)
        assert r["map"] == "26x16" and r["device"] == "cpu"
        assert r["env_steps_per_s"] > 0, r.get("error")
        assert (
            (r.get("physics_steps_per_s") or 0) > 0
            if r["cuda_graph"] == "off"
            else "physics_steps_per_s" not in r
        )
    table = (tmp_path / "env.md").read_text()
    assert "| 26x16 | 2 | off |" in table and "| 26x16 | 3 | physics |" in table


def test_env_bench_isolated_failure_is_recorded_not_raised(tmp_path):
    # cuda_graph=step needs cuda: the child fails at make_env; the parent records the error and goes on
    argv = ["env", "--device", "cpu", "--num-envs", "2", "--cuda-graph", "step", "off", "--steps", "1"]
    bench_main([*argv, "--warmup", "1", "--isolate", "yes", "--out", str(tmp_path), *TINY])
    step, off = json.loads((tmp_path / "env.json").read_text())
    assert step["env_steps_per_s"] is None and "needs a cuda device" in step["error"]
    assert off["env_steps_per_s"] > 0
