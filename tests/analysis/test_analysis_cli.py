"""``python -m deltaloco.tables`` on a tmp dir of constructed run dirs."""

from __future__ import annotations

import json

from deltaloco import tables as cli
from deltaloco.analysis import render

KEYS = ("sim", "fine", "efficiency", "generalization", "ablation", "settings")


def _no_flops(*args):
    return None


def test_cli_writes_every_format(runs_root, tmp_path, capsys):
    out = tmp_path / "out"
    rc = cli.main([f"runs={runs_root}", f"out={out}", "figures=true"], flops_fn=_no_flops)
    assert rc == 0
    for key in KEYS:
        for ext in (".md", ".tex", ".csv"):
            assert (out / f"table_{key}{ext}").is_file(), (key, ext)
    readme = (out / "README.md").read_text()
    assert readme.startswith(cli.README_MARK)
    assert "delta-26x16-standard-s0" in readme and "abc1234" in readme  # run + its commit
    png = out / "figures" / "learning_curves_26x16_standard.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "training_curves_" not in readme  # these constructed runs log no curriculum
    sim = render.read_csv(out / "table_sim.csv")
    assert sim.loc[(sim["row"] == "DELTA") & (sim["column"] == "iters_to_90"), "mean"].item() == 225.0
    # Regenerating into the same folder is allowed (README carries our mark).
    assert cli.main([f"runs={runs_root}", f"out={out}", "format=md"], flops_fn=_no_flops) == 0


def test_cli_json_to_stdout(runs_root, tmp_path, capsys):
    out = tmp_path / "out"
    rc = cli.main([f"runs={runs_root}", f"out={out}", "format=json"], flops_fn=_no_flops)
    assert rc == 0 and not out.exists()  # json writes nothing
    payload = json.loads(capsys.readouterr().out)
    assert [t["key"] for t in payload["tables"]] == list(KEYS)
    assert {r["name"] for r in payload["runs"]} == {
        "delta-26x16-standard-s0",
        "delta-26x16-standard-s1",
        "ame-26x16-standard-s0",
    }
    mlp_gaps = next(c for c in payload["tables"][0]["cells"] if c["row"] == "MLP" and c["column"] == "gaps")
    assert mlp_gaps["mean"] is None and mlp_gaps["display"].startswith("—")  # no runs: no number


def test_cli_missing_runs_dir_errors_clearly(tmp_path, capsys):
    rc = cli.main([f"runs={tmp_path / 'nope'}", f"out={tmp_path / 'out'}"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "config.yaml and metrics.csv" in err
    assert not (tmp_path / "out").exists()


def test_cli_refuses_to_write_into_runs_or_over_foreign_files(runs_root, tmp_path, capsys):
    assert cli.main([f"runs={runs_root}", f"out={runs_root / 'tables'}"], flops_fn=_no_flops) == 2
    assert "overlaps the runs directory" in capsys.readouterr().err
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "README.md").write_text("my notes\n")
    assert cli.main([f"runs={runs_root}", f"out={foreign}"], flops_fn=_no_flops) == 2
    assert (foreign / "README.md").read_text() == "my notes\n"
    assert not list(foreign.glob("table_*"))


def test_cli_times_the_efficiency_table_from_timing_runs(runs_root, tmp_path, capsys):
    from analysis_runs import make_run, metrics_frame

    timing = tmp_path / "timing"
    for name, enc, sec in (("t-ame", "ame", 6.0), ("t-delta", "delta", 2.0)):
        seg = {"first_iteration": 0, "device_name": "NVIDIA H100", "machine": "boot-1"}
        make_run(
            timing,
            name,
            encoder=enc,
            metrics=metrics_frame([0.0], plain_time=sec),
            status={"segments": [seg]},
        )
    out = tmp_path / "out"
    args = [f"runs={runs_root}", f"timing_runs={timing}", f"out={out}", "format=json"]
    assert cli.main(args, flops_fn=_no_flops) == 0
    payload = json.loads(capsys.readouterr().out)
    cells = {
        (c["row"], c["column"]): c for t in payload["tables"] for c in t["cells"] if t["key"] == "efficiency"
    }
    assert cells[("DELTA 26x16", "iter_time_s")]["mean"] == 2.0  # the timing run's, not runs_root's 3 s
    assert cells[("DELTA 26x16", "relative_speed")]["mean"] == 3.0
    assert {r["name"] for r in payload["timing_runs"]} == {"t-ame", "t-delta"}
    sims = [c for t in payload["tables"] for c in t["cells"] if t["key"] == "sim"]
    assert (
        next(c for c in sims if c["row"] == "DELTA" and c["column"] == "iters_to_90")["n"] == 2
    )  # runs_root's
    assert cli.main(args[:-1] + ["format=md"], flops_fn=_no_flops) == 0
    assert "Runs timed for the efficiency table" in (out / "README.md").read_text()
    # out inside the timing runs is refused like out inside runs
    assert cli.main(args[:2] + [f"out={timing / 't'}"], flops_fn=_no_flops) == 2


def test_cli_defaults_next_to_the_runs_and_never_rewrites_the_published_tables(
    runs_root, tmp_path, capsys, monkeypatch
):
    """``python -m deltaloco.tables`` with no arguments once rewrote results/tables from a user's runs."""
    from deltaloco.published import results_dir

    published = results_dir() / "tables"
    before = {p.name: p.read_bytes() for p in published.iterdir() if p.is_file()}
    monkeypatch.chdir(tmp_path)  # runs_root is tmp_path/runs: the default runs=runs
    assert cli.main([], flops_fn=_no_flops) == 0
    assert (tmp_path / "runs-tables" / "table_sim.md").is_file()
    assert "to runs-tables from 3 runs" in capsys.readouterr().out
    # a user's runs into results/: refused before anything is read or written
    assert cli.main([f"runs={runs_root}", f"out={published}"], flops_fn=_no_flops) == 2
    assert "published output is built from published runs only" in capsys.readouterr().err
    # the published runs need their output named (the default would land inside results/)
    assert cli.main([f"runs={results_dir() / 'runs'}"], flops_fn=_no_flops) == 2
    assert "out=results/tables" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in published.iterdir() if p.is_file()} == before


def test_run_lists_show_a_full_hash_short_and_json_keeps_it(runs_root, tmp_path, capsys):
    full = "0123456789abcdef0123456789abcdef01234567"
    status_path = runs_root / "delta-26x16-standard-s0" / "status.json"
    status = json.loads(status_path.read_text())
    status_path.write_text(json.dumps({**status, "commit": full}))
    out = tmp_path / "out"
    assert cli.main([f"runs={runs_root}", f"out={out}", "format=md"], flops_fn=_no_flops) == 0
    readme = (out / "README.md").read_text()
    assert "| 0123456 |" in readme and full not in readme
    capsys.readouterr()  # the md run's own messages
    assert cli.main([f"runs={runs_root}", f"out={tmp_path / 'j'}", "format=json"], flops_fn=_no_flops) == 0
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert full in {r["commit"] for r in runs}
