"""Every paper sweep composes and expands (Hydra's own machinery) to the expected jobs; the Slurm
launcher config composes (nothing is submitted)."""

from __future__ import annotations

import hydra.utils
import pytest

from deltaloco import sweep
from deltaloco.train import run_name

SEEDS = [f"seed={s}" for s in range(5)]


def _values(jobs, key):
    return sorted({o.split("=", 1)[1] for job in jobs for o in job if o.split("=", 1)[0] == key})


@pytest.mark.parametrize(
    ("name", "encoders", "maps", "curriculum"),
    [
        ("main", ["ame", "delta", "mlp"], ["std"], "standard"),
        ("fine", ["ame", "delta"], ["high", "std"], "fine"),
        (
            "ablation",
            ["delta", "delta_fixed_sampling", "delta_no_adaptive_patch", "delta_no_scout"],
            ["std"],
            "standard",
        ),
        ("efficiency", ["ame", "delta"], ["high", "std"], "standard"),
        ("resolution", ["ame", "delta"], ["std"], "standard"),
    ],
)
def test_sweep_expands_to_the_paper_jobs(name, encoders, maps, curriculum):
    jobs = sweep.expand(name)
    presets = 4 if name == "resolution" else 1
    assert len(jobs) == len(encoders) * len(maps) * presets * 5
    assert _values(jobs, "encoder") == encoders
    assert _values(jobs, "map") == maps
    assert _values(jobs, "curriculum") == [curriculum]
    assert _values(jobs, "seed") == [str(s) for s in range(5)]
    assert all(f"+sweep={name}" in job for job in jobs)
    # one run per job: no two jobs share their overrides
    assert len({tuple(sorted(j)) for j in jobs}) == len(jobs)


def test_seeds_and_extra_overrides():
    jobs = sweep.expand("main", seeds=2, overrides=["encoder=mlp", "train.max_iterations=7"])
    assert [sorted(o for o in j if o.startswith(("encoder", "seed"))) for j in jobs] == [
        ["encoder=mlp", "seed=0"],
        ["encoder=mlp", "seed=1"],
    ]
    assert all("train.max_iterations=7" in j for j in jobs)
    assert sweep.train_command("main", seeds=2)[-4:] == [
        "deltaloco.train",
        "-m",
        "+sweep=main",
        "seed=range(0,2)",
    ]
    assert sweep.shell_command("ablation") == "python -m deltaloco.train -m +sweep=ablation"


def test_bad_names_and_seeds_are_refused():
    with pytest.raises(ValueError, match="valid: ablation, efficiency, fine, main, resolution"):
        sweep.expand("nope")
    with pytest.raises(ValueError, match=">= 1"):
        sweep.sweep_arguments("main", seeds=0)
    with pytest.raises(SystemExit):
        sweep.main(["nope", "--dry-run"])


def test_resolution_presets_set_rows_and_cols_in_pairs():
    jobs = [j for j in sweep.expand("resolution", seeds=1) if "encoder=delta" in j]
    with sweep._hydra():
        tags = []
        for job in jobs:
            cfg, choices = sweep.job_config(sweep._compose(job))
            tags.append(cfg.map.tag)
            assert run_name(cfg, choices) == f"delta-{cfg.map.rows}x{cfg.map.cols}-standard-s0"
            assert cfg.train.runs_dir == "runs/resolution" and cfg.train.if_exists == "skip_or_resume"
    assert tags == ["26x16", "41x25", "81x49", "161x97"]


def test_efficiency_runs_are_short_and_do_not_evaluate():
    (job, *_) = sweep.expand("efficiency")
    with sweep._hydra():
        composed = sweep._compose(job)
        cfg, choices = sweep.job_config(composed)
    assert "hydra" not in cfg and composed.hydra.mode.name == "MULTIRUN"
    assert cfg.train.max_iterations == 200 and cfg.train.evaluator is None
    assert run_name(cfg, choices) == "ame-26x16-standard-s0"


def test_slurm_launcher_composes_and_instantiates_without_submitting(tmp_path):
    with sweep._hydra():
        cfg = sweep._compose(
            [
                "+sweep=main",
                "hydra/launcher=slurm",
                "hydra.launcher.partition=gpu",
                f"train.runs_dir={tmp_path}",
            ]
        )
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("submitit_launcher.SlurmLauncher")
    assert (launcher.partition, launcher.gpus_per_node, launcher.tasks_per_node) == ("gpu", 1, 1)
    assert launcher.timeout_min > 0 and launcher.max_num_timeout > 0
    assert str(tmp_path) in cfg.hydra.sweep.dir  # Hydra's job folders sit in the sweep's runs dir
    # (a key the plugin's schema lacks would already fail to compose) and the launcher object builds
    assert type(hydra.utils.instantiate(launcher)).__name__ == "SlurmLauncher"
