import math

import pandas as pd
import pytest

from deltaloco.analysis import compare


def _metrics(tmp_path, name, rows):
    d = tmp_path / name
    d.mkdir()
    pd.DataFrame(rows).to_csv(d / "metrics.csv", index=False)
    return d


def _rows(n, stage):
    return [
        {
            "iteration": i,
            "env_steps": 100 * (i + 1),
            "curriculum/mean_stage": stage(i),
            "curriculum/success_ema/hills": 0.1 * i,
            "curriculum/success_ema/gaps": 0.0,
            "curriculum/travel_ratio/hills": 0.5,
            "curriculum/travel_ratio/gaps": float("nan"),  # no gap episode ended that iteration
            "episode_length": 10.0 * i,
            "Termination/base_or_thigh_contact": 0.01,
        }
        for i in range(n)
    ]


def test_curves_average_over_terrains_and_windows_are_hand_checked(tmp_path):
    a = _metrics(tmp_path, "a", _rows(4, lambda i: 1.0 + i))
    c = compare.load(a)
    assert c["mean_stage"].tolist() == [1.0, 2.0, 3.0, 4.0]
    assert c["success_ema"].tolist() == pytest.approx([0.0, 0.05, 0.1, 0.15])
    assert c["travel_ratio"].tolist() == [0.5] * 4  # the NaN terrain is skipped, not averaged in as 0
    table = compare.window_table({"a": c}, window=2)
    assert table["first_iteration"].tolist() == [0, 2]
    assert table["mean_stage"].tolist() == [1.5, 3.5]
    assert table["episode_length"].tolist() == [5.0, 25.0]


def test_a_curve_a_run_did_not_log_is_missing_not_zero(tmp_path):
    rows = [{"iteration": i, "env_steps": i, "curriculum/stage/hills": 2.0} for i in range(3)]
    c = compare.load(_metrics(tmp_path, "old", rows))
    assert c["mean_stage"].tolist() == [2.0] * 3  # from the per-terrain stages
    assert c["contact_failures"].map(math.isnan).all()
    md = compare.to_markdown(compare.window_table({"old": c}, window=10))
    assert "| old | 0 | 2.000 |" in md and "—" in md


def test_cli_writes_png_and_tables_and_refuses_bad_input(tmp_path, capsys):
    a = _metrics(tmp_path, "a", _rows(6, lambda i: 1.0))
    b = _metrics(tmp_path, "b", _rows(6, lambda i: 1.0 + 0.1 * i))
    out = tmp_path / "cmp" / "arms.png"
    assert compare.main([f"runs=[{a},{b}]", "labels=[std1,std3]", f"out={out}", "window=3"]) == 0
    assert out.stat().st_size > 0
    table = pd.read_csv(out.with_suffix(".csv"))
    assert table[["run", "first_iteration"]].values.tolist() == [
        ["std1", 0],
        ["std1", 3],
        ["std3", 0],
        ["std3", 3],
    ]
    assert table["mean_stage"].tolist() == pytest.approx([1.0, 1.0, 1.1, 1.4])
    capsys.readouterr()
    assert compare.main([f"runs=[{a},{tmp_path / 'missing'}]", f"out={out}"]) == 2
    err = capsys.readouterr().err
    assert "no metrics.csv in" in err and "missing" in err and str(a) + "," not in err
    with pytest.raises(FileNotFoundError, match="no metrics.csv"):
        compare.load(tmp_path / "missing")
    assert compare.main([f"runs=[{a},{b}]", "labels=[x]", f"out={out}"]) == 2
    assert "1 labels for 2 runs" in capsys.readouterr().err
    assert compare.main([f"runs={a}", f"out={out}"]) == 2
    assert "runs must be a list" in capsys.readouterr().err
    with pytest.raises(ValueError, match="valid"):
        compare.plot({"a": compare.load(a)}, out, x="wall_time")


def test_at_compares_runs_and_arms_over_a_span_hand_checked(tmp_path, capsys):
    stages = {"d0": 1.0, "d1": 1.2, "m0": 2.0, "m1": 2.4}
    dirs = [
        _metrics(tmp_path, n, _rows(10, lambda i, s=s: s + (0.5 if i >= 5 else 0.0)))
        for n, s in stages.items()
    ]
    out = tmp_path / "cmp" / "arms.png"
    argv = ["runs=[" + ",".join(str(d) for d in dirs) + "]", f"out={out}", "at=5:10"]
    argv += ["arms=[DELTA,DELTA,MLP,MLP]"]
    assert compare.main(argv) == 0
    per_run = pd.read_csv(tmp_path / "cmp" / "arms_at_5-10.csv")
    assert per_run["arm"].tolist() == ["DELTA", "DELTA", "MLP", "MLP"]
    assert per_run["mean_stage"].tolist() == pytest.approx([1.5, 1.7, 2.5, 2.9])  # only iterations 5..9
    assert per_run["episode_length"].tolist() == pytest.approx([70.0] * 4)
    md = (tmp_path / "cmp" / "arms_at_5-10.md").read_text()
    assert "Iterations 5..9" in md
    assert "| DELTA | 2 | 1.600 ± 0.141 |" in md and "| MLP | 2 | 2.700 ± 0.283 |" in md
    # Welch: -1.1 / sqrt(0.02/2 + 0.08/2) = -4.92, df = 0.05^2 / ((0.01^2 + 0.04^2) / 1) = 1.47
    assert "| welch t (DELTA - MLP) |  | -4.92 |" in md and "| welch df |  | 1.5 |" in md
    assert "welch p" in capsys.readouterr().out


def test_at_refuses_a_span_a_run_did_not_log_and_bad_spans(tmp_path, capsys):
    a = _metrics(tmp_path, "a", _rows(10, lambda i: 1.0))
    short = _metrics(tmp_path, "short", _rows(6, lambda i: 1.0))
    out = tmp_path / "arms.png"
    for at, msg in (
        ("5:10", "'short' logged 1 of the 5 iterations 5..9"),
        ("9:3", "START < END"),
        ("x", "START:END"),
    ):
        assert compare.main([f"runs=[{a},{short}]", f"out={out}", f"at={at}"]) == 2
        assert msg in capsys.readouterr().err
    assert compare.main([f"runs=[{a},{short}]", f"out={out}", "at=0:5", "arms=[x]"]) == 2
    assert "1 arms for 2 runs" in capsys.readouterr().err
    assert not (tmp_path / "arms_at_5-10.md").exists()
