"""``python -m deltaloco.bench env``, ``env-profile`` and ``solver-accuracy`` on the CPU: rows, merging,
isolation, the breakdown, the accuracy check."""

import json

import pytest

from deltaloco.bench.__main__ import main as bench_main
from deltaloco.bench.env import merge_rows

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
    argv += ["--cuda-graph", "physics", "off", "--physics-only"]
    bench_main([*argv, "--warmup", "1", "--isolate", isolate, "--out", str(tmp_path), *TINY])
    rows = json.loads((tmp_path / "env.json").read_text())
    # per (map, num_envs): off, physics, then the physics-only ceiling (one env, one process when isolated)
    assert [(r["num_envs"], r["cuda_graph"]) for r in rows] == [
        (n, m) for n in (2, 3) for m in ("off", "physics", "physics-only")
    ]
    for r in rows:
        assert {"num_envs", "map", "env_steps_per_s", "device", "card", "commit", "date", "command"} <= set(r)
        assert (
            r["map"] == "26x16"
            and r["device"] == "cpu"
            and r["command"].startswith("python -m deltaloco.bench env")
        )
        assert r["env_steps_per_s"] > 0, r.get("error")
        assert ((r.get("physics_steps_per_s") or 0) > 0) == (r["cuda_graph"] == "off")
    table = (tmp_path / "env.md").read_text()
    assert "| 26x16 | 2 | off |" in table and "| 26x16 | 3 | physics-only |" in table
    assert (tmp_path / "env.png").read_bytes()[:4] == b"\x89PNG"


def test_env_bench_isolated_failure_is_recorded_not_raised(tmp_path):
    # cuda_graph=step needs cuda: recorded in its row, the other setting of the same process is measured
    argv = ["env", "--device", "cpu", "--num-envs", "2", "--cuda-graph", "step", "off", "--steps", "1"]
    bench_main([*argv, "--warmup", "1", "--isolate", "yes", "--out", str(tmp_path), *TINY])
    off, step = json.loads((tmp_path / "env.json").read_text())
    assert (
        step["cuda_graph"] == "step"
        and step["env_steps_per_s"] is None
        and "needs a cuda device" in step["error"]
    )
    assert off["env_steps_per_s"] > 0


def test_a_cpu_run_keeps_other_cards_rows_and_writes_to_runs_by_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["env", "--device", "cpu", "--num-envs", "2", "--steps", "1", "--warmup", "1", *TINY]
    bench_main(argv)
    out = tmp_path / "runs" / "bench"
    assert not (tmp_path / "results").exists()  # results/bench only when --out names it
    (cpu,) = json.loads((out / "env.json").read_text())
    # the same setting measured on a GPU, and an older CPU row of it
    gpu = {**cpu, "card": "NVIDIA H100 80GB HBM3", "device": "cuda", "env_steps_per_s": 1e5}
    stale = {**cpu, "env_steps_per_s": 1.0}
    (out / "env.json").write_text(json.dumps([gpu, stale]))
    bench_main(argv)
    rows = json.loads((out / "env.json").read_text())
    assert rows[0] == gpu  # another card's row of the same setting is kept as it was
    assert len(rows) == 2 and rows[1]["card"] == cpu["card"] and rows[1]["env_steps_per_s"] != 1.0
    table = (out / "env.md").read_text()
    assert "## NVIDIA H100 80GB HBM3" in table and f"## {cpu['card']}" in table
    # a GPU machine's output merged in without measuring: its row replaces the older one of its key only
    newer = tmp_path / "gpu_env.json"
    newer.write_text(json.dumps([{**gpu, "env_steps_per_s": 2e5}]))
    bench_main(["env", "--merge", str(newer), "--out", str(out)])
    assert [r["env_steps_per_s"] for r in json.loads((out / "env.json").read_text())] == [
        2e5,
        rows[1]["env_steps_per_s"],
    ]
    with pytest.raises(SystemExit, match="not a readable env.json"):
        bench_main(["env", "--merge", str(tmp_path / "missing.json"), "--out", str(out)])


def test_merge_rows_replaces_by_card_map_envs_mode_and_overrides():
    def row(card, n, mode, rate, overrides=()):
        return {"card": card, "map": "41x25", "num_envs": n, "cuda_graph": mode, "overrides": list(overrides),
                "env_steps_per_s": rate}  # fmt: skip

    old = [row("H100", 4096, "off", 1), row("H100", 4096, "physics", 2), row("H200", 4096, "physics", 3)]
    new = [row("H100", 4096, "physics", 20), row("H100", 4096, "physics", 30, ["env.solver.njmax=1024"])]
    merged = merge_rows(old, new)
    assert [r["env_steps_per_s"] for r in merged] == [1, 20, 3, 30]


def test_env_profile_breaks_the_step_into_its_parts(tmp_path):
    from deltaloco.envs.step_profile import STEP_PARTS

    argv = ["env-profile", "--device", "cpu", "--num-envs", "2", "--map", "26x16", "--steps", "2"]
    bench_main([*argv, "--warmup", "4", "--out", str(tmp_path), *TINY])
    record = json.loads((tmp_path / "env_profile.json").read_text())
    parts = {p["part"]: p for p in record["parts"]}
    assert list(parts) == list(STEP_PARTS)
    assert all(p["eager_ms"] > 0 and p["replayed_ms"] > 0 for p in parts.values())
    assert parts["physics"]["warp_launches"] > 4 * 10  # eager substeps launch many kernels
    assert record["host_syncs_per_step"]["eager"]["calls"] == 0
    assert record["host_syncs_per_step"]["physics replayed"]["calls"] == 0
    assert set(record["whole_step"]) == {"off", "physics", "physics-only"}
    assert all(v["env_steps_per_s"] > 0 for v in record["whole_step"].values())
    text = (tmp_path / "env_profile.md").read_text()
    assert "| physics |" in text and "| elevation_map |" in text and "Host syncs in one step" in text


@pytest.mark.slow
def test_solver_accuracy_reports_the_error_of_a_capped_solver(tmp_path):
    argv = ["solver-accuracy", "--device", "cpu", "--num-envs", "2", "--settings", "20/10", "2/10"]
    argv += ["--reference", "40/20", "--drop-seconds", "0.02", "--walk-seconds", "0.04", "--local-every", "4"]
    bench_main([*argv, "--out", str(tmp_path), *TINY])
    record = json.loads((tmp_path / "solver_accuracy.json").read_text())
    rows = {(r["scenario"], r["setting"]): r for r in record["rows"]}
    assert {s for s, _ in rows} == {"drop", "walk", "explore"}
    # 20 iterations never bind here (the reference's own result); 2 do, and the one-step error shows it
    assert rows[("walk", "20/10")]["step_joint_vel"] == 0.0 and rows[("walk", "20/10")]["capped"] == 0.0
    assert rows[("walk", "2/10")]["capped"] > 0.5 and rows[("walk", "2/10")]["step_joint_vel"] > 0.01
    assert rows[("walk", "floor")]["step_joint_vel"] == 0.0  # the floor is a trajectory measure only
    assert "| explore | 2/10 |" in (tmp_path / "solver_accuracy.md").read_text()


def test_env_bench_times_the_env_on_a_policys_actions(tmp_path, monkeypatch):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "export"))
    from export_helpers import make_run

    import deltaloco.rundir as rundir

    run, _ = make_run(tmp_path, ["encoder=mlp"], iteration=7)
    calls = []
    real = rundir.load_policy

    def counting(target, **kwargs):  # noqa: ANN001, ANN202 - the bench's actor, counting its calls
        policy = real(target, **kwargs)
        forward = policy.actor.forward

        def counted(*args, **kw):  # noqa: ANN002, ANN003, ANN202
            calls.append(kw.get("stochastic_output"))
            return forward(*args, **kw)

        policy.actor.forward = counted
        return policy

    monkeypatch.setattr(rundir, "load_policy", counting)
    out = tmp_path / "bench"
    argv = ["env", "--device", "cpu", "--num-envs", "2", "--steps", "2", "--warmup", "1", "--settle", "3"]
    bench_main([*argv, "--isolate", "no", "--policy", str(run), "--out", str(out), *TINY])
    (row,) = json.loads((out / "env.json").read_text())
    assert (
        row["actions"] == "policy run@7 after 3 steps"
        and row["map"] == "26x16"
        and row["env_steps_per_s"] > 0
    )
    assert calls == [True] * (1 + 3 + 2)  # warm-up, settle and timed steps, all sampled
    # random actions of the same setting are other rows, not replacements
    bench_main([*argv, "--isolate", "no", "--out", str(out), *TINY])
    bench_main(
        [*argv[:-2], "--settle", "0", "--action-std", "3", "--isolate", "no", "--out", str(out), *TINY]
    )
    assert [r["actions"] for r in json.loads((out / "env.json").read_text())] == [
        "policy run@7 after 3 steps",
        "random after 3 steps",
        "normal std 3",
    ]
    assert "| 26x16 | 2 | physics | policy run@7 after 3 steps |" in (out / "env.md").read_text()
    with pytest.raises(SystemExit, match="exclude each other"):
        bench_main([*argv, "--action-std", "3", "--policy", str(run), "--out", str(out)])
    with pytest.raises(SystemExit, match="the policy's input is the 26x16 map"):
        bench_main([*argv, "--map", "41x25", "--policy", str(run), "--out", str(out)])
    with pytest.raises(SystemExit, match="--policy: .*no such run directory"):
        bench_main([*argv, "--policy", str(tmp_path / "missing"), "--out", str(out)])
