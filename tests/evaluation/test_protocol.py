"""Episode layout, checkpoint resolution and the never-overwrite output rule (no simulator)."""

import pytest
import torch

from deltaloco.evaluate import EVAL_COLUMNS, main, new_output_path, write_rows
from deltaloco.evaluation.protocol import episode_layout, episode_stats, resolve_checkpoint


def test_episode_layout_deals_every_episode_once():
    batches = episode_layout(3, 5, 4)  # 15 episodes in batches of 4 envs
    assert len(batches) == 4 and all(b.shape == (4,) for b in batches)
    flat = torch.cat(batches)
    assert flat.tolist() == [0] * 5 + [1] * 5 + [2] * 5 + [-1]
    with pytest.raises(ValueError, match=">= 1"):
        episode_layout(0, 5, 4)


def test_episode_stats_ignore_nan_and_use_sample_std():
    m, s = episode_stats(torch.tensor([1.0, float("nan"), 3.0]))
    assert m == pytest.approx(2.0) and s == pytest.approx(2**0.5)
    m, s = episode_stats(torch.tensor([float("nan")]))
    assert m != m and s != s


def _fake_run(tmp_path, *its):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text("seed: 0\n")
    for it in its:
        (run / "checkpoints" / f"model_{it}.pt").write_bytes(b"")
    return run


def test_resolve_checkpoint_latest_named_and_file(tmp_path):
    run = _fake_run(tmp_path, 50, 100, 9)
    assert resolve_checkpoint(run).iteration == 100
    assert resolve_checkpoint(run, iteration=9).path.name == "model_9.pt"
    ref = resolve_checkpoint(run / "checkpoints" / "model_50.pt")
    assert (ref.run_dir, ref.iteration) == (run.resolve(), 50)
    with pytest.raises(FileNotFoundError, match=r"valid: \[9, 50, 100\]"):
        resolve_checkpoint(run, iteration=7)


def test_missing_or_incomplete_run_dir_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(FileNotFoundError, match="no such run directory"):
        resolve_checkpoint(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"not a run directory \(no config.yaml\)"):
        resolve_checkpoint(tmp_path / "empty")
    (tmp_path / "empty" / "config.yaml").write_text("seed: 0\n")
    with pytest.raises(FileNotFoundError, match="no checkpoints/model_<it>.pt"):
        resolve_checkpoint(tmp_path / "empty")
    assert main([f"run={tmp_path / 'nope'}"]) == 2
    assert "no such run directory" in capsys.readouterr().err


def test_outputs_are_never_overwritten_and_sort_after(tmp_path):
    row = {c: 0 for c in EVAL_COLUMNS} | {"suite": "training", "item": "hills", "success_rate": float("nan")}
    paths = []
    for _ in range(3):
        p = new_output_path(tmp_path, 7)
        paths.append(write_rows(p, [row]))
    assert len(set(paths)) == 3 and sorted(paths) == paths
    assert paths[0].read_text().splitlines()[0] == ",".join(EVAL_COLUMNS)
    with pytest.raises(FileExistsError):
        write_rows(paths[0], [row])
