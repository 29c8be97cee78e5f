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
    rc = cli.main(["--runs", str(runs_root), "--out", str(out), "--figures"], flops_fn=_no_flops)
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
    assert cli.main(["--runs", str(runs_root), "--out", str(out), "--format", "md"], flops_fn=_no_flops) == 0


def test_cli_json_to_stdout(runs_root, tmp_path, capsys):
    out = tmp_path / "out"
    rc = cli.main(["--runs", str(runs_root), "--out", str(out), "--format", "json"], flops_fn=_no_flops)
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
    rc = cli.main(["--runs", str(tmp_path / "nope"), "--out", str(tmp_path / "out")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "config.yaml and metrics.csv" in err
    assert not (tmp_path / "out").exists()


def test_cli_refuses_to_write_into_runs_or_over_foreign_files(runs_root, tmp_path, capsys):
    assert cli.main(["--runs", str(runs_root), "--out", str(runs_root / "tables")], flops_fn=_no_flops) == 2
    assert "overlaps the runs directory" in capsys.readouterr().err
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "README.md").write_text("my notes\n")
    assert cli.main(["--runs", str(runs_root), "--out", str(foreign)], flops_fn=_no_flops) == 2
    assert (foreign / "README.md").read_text() == "my notes\n"
    assert not list(foreign.glob("table_*"))
