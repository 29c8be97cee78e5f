"""The runner on a real (small, CPU) env: the rollout makes no host sync (the env's periodic NaN check
aside), and a checkpoint of non-finite parameters is refused."""

from collections import Counter

import pytest
import torch

from deltaloco.config import compose, rsl_rl_config
from deltaloco.envs.sync_guard import count_host_syncs
from deltaloco.rl.runner import DeltaRunner, NonFiniteModelError
from deltaloco.rundir import MetricsTable
from deltaloco.train import build_env

SMALL_TERRAIN = ["terrain.grid.stages=[1,10]", "terrain.resolution=0.05"]


def _runner(tmp_path, *overrides: str) -> DeltaRunner:
    cfg = compose(["train=smoke", "train.runner.num_steps_per_env=6", *SMALL_TERRAIN, *overrides])
    torch.manual_seed(0)
    tmp_path.mkdir()
    env = build_env(cfg, "cpu")
    env.nan_check_interval = 10**9  # the env's own check: one sync per interval, tested with the env
    run_cfg = rsl_rl_config(cfg) | {"save_interval": 10**9}
    runner = DeltaRunner(env, run_cfg, run_dir=tmp_path, device="cpu", print_every=10**9)
    runner.open_records(status={}, metrics=MetricsTable(tmp_path / "metrics.csv"))
    return runner


def _rollout_syncs(tmp_path, *overrides: str) -> Counter:
    """Syncing calls counted from the iteration's first ``act`` to its ``compute_returns`` (the rollout:
    rsl-rl's loop of act, env step, its optional NaN check, process_env_step and the logger's step)."""
    runner = _runner(tmp_path, *overrides)
    marks: dict[str, Counter] = {}
    act, returns = runner.alg.act, runner.alg.compute_returns
    with count_host_syncs() as syncs:

        def first_act(obs):  # noqa: ANN001, ANN202
            marks.setdefault("start", Counter(syncs))
            return act(obs)

        def end(obs):  # noqa: ANN001, ANN202
            marks["end"] = Counter(syncs)
            return returns(obs)

        runner.alg.act, runner.alg.compute_returns = first_act, end
        runner.learn(1)
    return Counter({k: v for k, v in (marks["end"] - marks["start"]).items() if k != "_inside"})


def test_a_rollout_makes_no_host_sync_and_rsl_rls_nan_check_would(tmp_path):
    assert compose().train.runner.check_for_nan is False  # the env checks (observations and rewards)
    assert _rollout_syncs(tmp_path / "a") == Counter()
    # rsl-rl's check: bool() of isnan().any() per observation group, rewards and dones, every step
    assert _rollout_syncs(tmp_path / "b", "train.runner.check_for_nan=true") == Counter(
        {"Tensor.__bool__": 6 * 4}
    )


def test_a_checkpoint_of_non_finite_parameters_is_refused_and_the_last_one_kept(tmp_path):
    runner = _runner(tmp_path / "run")
    runner.learn(1)  # rsl-rl saves model_0.pt at the end
    saved = sorted(p.name for p in (tmp_path / "run" / "checkpoints").iterdir())
    assert saved == ["model_0.pt"]
    with torch.no_grad():
        next(runner.alg.critic.parameters())[0].fill_(float("nan"))
    with pytest.raises(
        NonFiniteModelError, match=r"not saving model_5.pt: parameter critic\..* is not finite"
    ):
        runner.save(str(tmp_path / "run" / "model_5.pt"))
    assert sorted(p.name for p in (tmp_path / "run" / "checkpoints").iterdir()) == saved
    assert runner.logger.status["last_checkpoint"] == "checkpoints/model_0.pt"
