"""Table builders on constructed run dirs: hand-computed cells, "—" for missing runs, N/C."""

from __future__ import annotations

import json
import math

import pytest
from analysis_runs import eval_rows, make_run, metrics_frame

from deltaloco.analysis import paper
from deltaloco.analysis.runs import load_runs
from deltaloco.analysis.settings import build_settings
from deltaloco.analysis.tables import build_ablation, build_efficiency, build_fine, build_sim


def _no_flops(encoder, map_tag, config):
    return None


def test_sim_cells_hand_computed(runs_root):
    t = build_sim(load_runs(runs_root))
    ss = t.cell("DELTA", "stepping_stones")
    # Per run: episode-weighted over eval seeds (0.99, 0.97) -> 0.98 and (0.96, 0.94) -> 0.95.
    assert (ss.n, ss.mean) == (2, pytest.approx(96.5))
    assert ss.std == pytest.approx(1.5 * math.sqrt(2))
    assert ss.display() == "96.5 ± 2.1 (n=2)"
    overall = t.cell("DELTA", "overall_avg")  # (7 x 0.9 + 0.98) / 8 and (7 x 0.9 + 0.95) / 8
    assert overall.mean == pytest.approx(100 * (0.91 + 0.90625) / 2)
    it = t.cell("DELTA", "iters_to_90")  # seed 0 completes 3 at iteration 200, seed 1 at 250
    assert (it.mean, it.n) == (225.0, 2) and it.std == pytest.approx(25 * math.sqrt(2))
    hours = t.cell("DELTA", "hours_to_90")  # 400 s and 1000 s of non-evaluation training time
    assert hours.mean == pytest.approx((400 + 1000) / 2 / 3600)
    # env steps logged with the 200th and 250th iterations (the fixture logs 4096 per 0-based index)
    steps = t.cell("DELTA", "steps_to_90")
    assert (steps.n, steps.mean) == (2, pytest.approx((199 + 249) * 4096 / 2 / 1e6))
    equivalent = t.cell("DELTA", "paper_iters_to_90")
    assert equivalent.mean == pytest.approx((199 + 249) * 4096 / 2 / 80_000)
    assert equivalent.paper.mean == 2210 and steps.paper.mean == pytest.approx(2210 * 0.08)
    assert steps.paper.std == pytest.approx(160 * 0.08)
    assert any("ASSUMING each of the paper's iterations" in f for f in t.footnotes)
    assert t.cell("DELTA", "overall_avg").paper.mean == paper.SIM["DELTA"]["overall_avg"].mean


def test_missing_runs_show_dash_and_footnote(runs_root):
    t = build_sim(load_runs(runs_root))
    cell = t.cell("MLP", "gaps")
    assert math.isnan(cell.mean) and cell.n == 0
    assert cell.display().startswith("—") and cell.notes
    assert "no finished run for MLP" in t.footnotes[cell.notes[0] - 1]
    assert cell.paper_display() == "85.4"  # the paper's value still shown beside it
    fine = build_fine(load_runs(runs_root))  # no fine-curriculum runs at all
    assert all(fine.cell(r, c.key).display().startswith("—") for r in fine.rows for c in fine.columns)


def test_nc_when_never_converged(runs_root):
    t = build_sim(load_runs(runs_root))
    cell = t.cell("AME", "iters_to_90")
    assert cell.text == "N/C" and cell.display().startswith("N/C (n=1)")
    for col in ("steps_to_90", "paper_iters_to_90", "hours_to_90"):
        assert t.cell("AME", col).display().startswith("N/C (n=1)")
    assert t.cell("AME", "paper_iters_to_90").paper_display() == "8,890 ± 1,475"
    assert any("within 300 iterations" in t.footnotes[i - 1] for i in cell.notes)
    # AME has no evals/: its SR comes from metrics.csv, and the footnote says so.
    sr = t.cell("AME", "gaps")
    assert sr.mean == pytest.approx(60.0)
    assert any("in-training evaluation" in t.footnotes[i - 1] for i in sr.notes)


def test_partial_nc_counts_converged_seeds_only(tmp_path):
    root = tmp_path / "runs"
    make_run(root, "a", encoder="delta", seed=0, metrics=metrics_frame([0.95, 0.95, 0.95]))
    make_run(root, "b", encoder="delta", seed=1, metrics=metrics_frame([0.95, 0.5, 0.95]))
    cell = build_sim(load_runs(root)).cell("DELTA", "iters_to_90")
    assert (cell.mean, cell.n) == (150.0, 1)
    assert cell.display() == "150 (n=1) [1/2 N/C]"


def _on_machine(run_dir, machine, card="NVIDIA H100"):
    """Give a hand-made run one recorded process on ``machine`` (a boot id)."""
    status = json.loads((run_dir / "status.json").read_text())
    status["segments"] = [{"first_iteration": 0, "device_name": card, "machine": machine}]
    (run_dir / "status.json").write_text(json.dumps(status))


def test_efficiency_iteration_time_and_relative_speed(runs_root):
    t = build_efficiency(load_runs(runs_root), flops_fn=_no_flops)
    it = t.cell("DELTA 26x16", "iter_time_s")  # plain iterations take 2 s and 4 s
    assert (it.mean, it.n) == (pytest.approx(3.0), 2)
    # no machine ids in these status.json files: their times are shown, but never divided
    rel = t.cell("DELTA 26x16", "relative_speed")
    assert rel.display().startswith("—")
    assert any("timed on one machine" in t.footnotes[k - 1] for k in rel.notes)
    for run in ("delta-26x16-standard-s0", "delta-26x16-standard-s1", "ame-26x16-standard-s0"):
        _on_machine(runs_root / run, "boot-a")
    t = build_efficiency(load_runs(runs_root), flops_fn=_no_flops)
    assert t.cell("AME 26x16", "relative_speed").mean == pytest.approx(1.0)
    rel = t.cell("DELTA 26x16", "relative_speed")  # AME's 8 s over the DELTA seeds' mean 3 s
    assert (rel.mean, rel.n) == (pytest.approx(8.0 / 3.0), 2)
    assert t.cell("AME 26x16", "flops_m").display().startswith("—")
    assert t.cell("DELTA 41x25", "relative_speed").display().startswith("—")


def test_relative_speed_divides_times_of_one_machine_only(tmp_path):
    # Machine a: AME 8 s, DELTA 2 s (4x). Machine b, 1.5x slower: AME 12 s, DELTA 3 s (4x again).
    # Machine c timed only a DELTA run (1 s): no AME beside it, so it enters no ratio.
    arms = [("ame_a", "ame", 8.0, "a"), ("delta_a", "delta", 2.0, "a"), ("ame_b", "ame", 12.0, "b")]
    arms += [("delta_b", "delta", 3.0, "b"), ("delta_c", "delta", 1.0, "c")]
    for seed, (name, enc, sec, machine) in enumerate(arms):
        _on_machine(
            make_run(tmp_path, name, encoder=enc, seed=seed, metrics=metrics_frame([0.5], plain_time=sec)),
            machine,
        )
    t = build_efficiency(load_runs(tmp_path), flops_fn=_no_flops)
    rel = t.cell("DELTA 26x16", "relative_speed")
    # pooled across machines this would be 10 / 2 = 5x; per machine it is 4x on both
    assert (rel.mean, rel.std, rel.n) == (pytest.approx(4.0), pytest.approx(0.0), 2)
    assert any("over 2 machines" in t.footnotes[k - 1] for k in rel.notes)
    assert t.cell("DELTA 26x16", "iter_time_s").mean == pytest.approx(2.0)  # times still pool: (2+3+1)/3


def test_each_process_first_iteration_is_warm_up(tmp_path):
    metrics = metrics_frame([0.5, 0.5])  # plain iterations 2 s
    metrics.loc[metrics["iteration"].isin([1, 51]), "time_iter_s"] = 30.0  # graph capture after a start
    # iteration 1 follows a checkpointed iteration 0, so it is no process's first: it stays
    segments = [
        {"first_iteration": 0, "last_iteration": 50, "device_name": "X", "machine": "m"},
        {"first_iteration": 51, "device_name": "X", "machine": "m"},
    ]
    make_run(tmp_path, "r", encoder="delta", metrics=metrics, status={"segments": segments})
    (run,) = load_runs(tmp_path).runs
    assert 51 not in set(run.timed.rows["iteration"]) and 1 in set(run.timed.rows["iteration"])
    plain = 100 - 2 - 1 - 1  # 2 evaluated, 1 checkpointed (iteration 0), iteration 51 warm-up
    t = build_efficiency(load_runs(tmp_path), flops_fn=_no_flops)
    assert t.cell("DELTA 26x16", "iter_time_s").mean == pytest.approx((30 + (plain - 1) * 2) / plain)


@pytest.mark.parametrize(
    "first_segment",
    [
        {"device_name": "NVIDIA H200"},  # another card
        {"device_name": "NVIDIA H100", "reconstructed": True},  # legacy status.json: card not known
    ],
)
def test_efficiency_times_a_resumed_run_on_its_last_card_only(tmp_path, first_segment):
    metrics = metrics_frame([0.5, 0.5])  # iterations 0..99, plain ones 2 s
    metrics.loc[metrics["iteration"] < 50, "time_iter_s"] += 8.0  # the first stretch ran elsewhere: 10 s
    segments = [
        {"first_iteration": 0, "last_iteration": 49, **first_segment},
        {"first_iteration": 50, "device_name": "NVIDIA H100"},
    ]
    make_run(tmp_path, "r", encoder="delta", metrics=metrics, status={"segments": segments})
    t = build_efficiency(load_runs(tmp_path), flops_fn=_no_flops)
    cell = t.cell("DELTA 26x16", "iter_time_s")
    assert cell.mean == pytest.approx(2.0)
    (note,) = [t.footnotes[k - 1] for k in cell.notes if "processes" in t.footnotes[k - 1]]
    assert "1 of its 2 processes, those trained on NVIDIA H100" in note and "(49 of 100 iterations)" in note
    # without segments every iteration counts: 48 plain ones of 10 s (0 checkpoints, 49 evaluates) and 49 of 2 s
    make_run(tmp_path / "old", "r", encoder="delta", metrics=metrics)
    assert build_efficiency(load_runs(tmp_path / "old"), flops_fn=_no_flops).cell(
        "DELTA 26x16", "iter_time_s"
    ).mean == pytest.approx((48 * 10 + 49 * 2) / 97)


def test_efficiency_times_runs_at_one_env_count(tmp_path):
    plain = metrics_frame([0.5, 0.5])  # plain iterations take 2 s
    for seed in (0, 1):
        make_run(tmp_path, f"gpu_s{seed}", encoder="delta", seed=seed, metrics=plain)
        _set_config(tmp_path / f"gpu_s{seed}", env__num_envs=None, env__num_envs_cuda=4096, device="cuda")
    few = metrics_frame([0.5, 0.5]).assign(time_iter_s=0.5)  # a 1024-env run iterates faster
    make_run(tmp_path, "few_envs", encoder="delta", seed=2, metrics=few)
    _set_config(tmp_path / "few_envs", env__num_envs=1024)
    runs = load_runs(tmp_path)
    assert sorted(r.num_envs for r in runs.runs) == [1024, 4096, 4096]
    t = build_efficiency(runs, flops_fn=_no_flops)
    cell = t.cell("DELTA 26x16", "iter_time_s")
    assert (cell.mean, cell.n) == (pytest.approx(2.0), 2)
    (note,) = [t.footnotes[k - 1] for k in cell.notes if "left out" in t.footnotes[k - 1]]
    assert "at 4096 envs" in note and "few_envs (1024 envs)" in note and "gpu_s0" not in note
    assert any("left out" in t.footnotes[k - 1] for k in t.cell("DELTA 26x16", "relative_speed").notes)


def test_efficiency_flops_from_flops_module(runs_root):
    pytest.importorskip("deltaloco.flops")
    t = build_efficiency(load_runs(runs_root))
    # The same encoder at both map sizes: DELTA's cost does not depend on the map (paper's claim,
    # counted by deltaloco.flops on the real modules).
    a, b = t.cell("DELTA 26x16", "flops_m").mean, t.cell("DELTA 41x25", "flops_m").mean
    assert math.isfinite(a) and a == pytest.approx(b)
    assert t.cell("AME 41x25", "flops_m").mean > t.cell("AME 26x16", "flops_m").mean


def test_ablation_pools_episode_stats(tmp_path):
    root = tmp_path / "runs"
    attn = eval_rows(
        "attention",
        "stepping_stones",
        [1.0, 1.0],
        episodes=3,
        gt_steppable_ratio_mean=0.5,
        gt_steppable_ratio_std=0.0,
        ft_attention_ratio_mean=2.0,
        ft_attention_ratio_std=0.0,
    )
    attn[1].update(gt_steppable_ratio_mean=0.7)
    make_run(root, "s0", encoder="delta_no_scout", seed=0, metrics=metrics_frame([0.5]), evals=attn)
    t = build_ablation(load_runs(root))
    gt = t.cell("w/o Scout", "gt_steppable")
    # Episodes: three at 50 % and three at 70 % -> mean 60, sample std sqrt(6 * 10^2 / 5).
    assert gt.mean == pytest.approx(60.0) and gt.std == pytest.approx(math.sqrt(120.0))
    assert gt.display() == "60.0 ± 11.0 (n=1, 6 ep.)"
    assert t.cell("DELTA", "gt_steppable").display().startswith("—")


def test_settings_read_from_run_configs(runs_root):
    t = build_settings(load_runs(runs_root), compose_fallback=False)
    assert t.cell("L / D", "value").text == "3 / 64"  # from conf/encoder/delta.yaml via the runs
    assert t.cell("Map extent (m)", "value").text == "2.0×1.2"
    # d_p is no config key: the observation layout's length; n_j counts robot.joint_names.
    assert t.cell("d_p / n_j", "value").text == "48 / 12"
    # No 41x25 DELTA run and no fallback: the high-res shape is unknown, so the row is "—".
    assert t.cell("(H×W×C) std / high", "value").text == "—"


def _set_config(run_dir, **dotted):
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(run_dir / "config.yaml")
    for key, value in dotted.items():
        OmegaConf.update(cfg, key.replace("__", "."), value, force_add=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg))


def _mixed_notes(table, row, col):
    return [
        table.footnotes[i - 1]
        for i in table.cell(row, col).notes
        if "configs differ" in table.footnotes[i - 1]
    ]


def test_seeds_that_differ_only_at_runtime_pool_without_a_note(runs_root):
    _set_config(runs_root / "delta-26x16-standard-s1", train__max_wall_s=99.0, env__cuda_graph="off")
    t = build_sim(load_runs(runs_root))
    assert not any("configs differ" in n for n in t.footnotes)
    assert t.cell("DELTA", "stepping_stones").n == 2


def test_seeds_with_different_settings_are_footnoted(runs_root):
    s1 = runs_root / "delta-26x16-standard-s1"
    _set_config(s1, train__runner__actor__distribution_cfg__init_std=1.0, env__solver__new_knob=1)
    t = build_sim(load_runs(runs_root))
    for col in ("stepping_stones", "iters_to_90", "hours_to_90"):
        (note,) = _mixed_notes(t, "DELTA", col)
        # the changed setting first, with both runs' values; then the key only the newer run has
        assert "delta-26x16-standard-s0, delta-26x16-standard-s1" in note
        assert note.index("distribution_cfg.init_std (3.0 / 1.0)") < note.index("new_knob (<absent> / 1)")
    assert not _mixed_notes(t, "AME", "gaps")  # one run: nothing to pool
    eff = build_efficiency(load_runs(runs_root), flops_fn=_no_flops)
    assert _mixed_notes(eff, "DELTA 26x16", "iter_time_s")
