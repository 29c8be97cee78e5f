import csv
import json
from datetime import timedelta

from deltaloco.rl.logging import MetricsTable, Progress, progress_line, read_status, write_status


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_metrics_table_widens_header_and_truncates_on_resume(tmp_path):
    path = tmp_path / "metrics.csv"
    table = MetricsTable(path)
    table.append({"iteration": 0, "a": 1.5, "evaluated": False})
    table.append({"iteration": 1, "a": 2.0, "evaluated": True, "eval_sr/hills": 0.5})
    table.append({"iteration": 2, "a": float("nan"), "evaluated": False})
    got = rows(path)
    assert [r["iteration"] for r in got] == ["0", "1", "2"]
    assert got[0]["eval_sr/hills"] == "" and got[1]["eval_sr/hills"] == "0.5"
    assert got[1]["evaluated"] == "1" and got[2]["a"] == ""
    resumed = MetricsTable(path, keep_upto=1)
    resumed.append({"iteration": 2, "a": 3.0, "evaluated": False})
    assert [r["a"] for r in rows(path)] == ["1.5", "2.0", "3.0"]


def test_status_round_trip(tmp_path):
    write_status(tmp_path / "status.json", {"state": "running", "iteration": 3})
    assert read_status(tmp_path / "status.json") == {"state": "running", "iteration": 3}
    assert json.loads((tmp_path / "status.json").read_text())["state"] == "running"
    assert read_status(tmp_path / "missing.json") == {}


def test_progress_excludes_evaluated_and_checkpointed_iterations():
    p = Progress(total=10)
    p.add(1.0, plain=True)
    p.add(100.0, plain=False)
    p.add(3.0, plain=True)
    assert p.mean_iteration_s() == 2.0
    assert p.eta(3) == timedelta(seconds=12)
    row = {
        "iteration": 3,
        "steps_per_s": 1234.0,
        "time_collect_s": 0.5,
        "time_learn_s": 0.25,
        "reward_per_step": 0.01,
        "curriculum/stage/hills": 2.5,
        "evaluated": False,
    }
    line = progress_line(row, 10, p.eta(3), ["hills"])
    assert "it 3/10" in line and "1,234 steps/s" in line and "hills 2.50" in line and "ETA 0:00:12" in line
