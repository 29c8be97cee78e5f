"""``python -m deltaloco.train encoder=delta map=high``: train one policy with rsl-rl PPO.

Builds the env (``deltaloco.envs.make_env(cfg, device)``), the rsl-rl runner (:class:`DeltaRunner`, with
:class:`SmoothPPO` and the :class:`TerrainModel` actor/critic) and a run directory
``<train.runs_dir>/<name>/`` with ``config.yaml``, ``metrics.csv``, ``checkpoints/``, ``status.json``
(docs/architecture.md, docs/training.md). ``resume=<run dir>`` continues an unfinished run from its
latest checkpoint with the run's stored config; a finished run is never written to.
"""

from __future__ import annotations

import copy
import random
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
import hydra.utils
import torch
from omegaconf import DictConfig, OmegaConf

from deltaloco.config import conf_dir, resolve_device
from deltaloco.provenance import device_name, git_commit
from deltaloco.rl.logging import MetricsTable, read_status, write_status
from deltaloco.rl.runner import DeltaRunner, WallBudgetReached, latest_checkpoint


def run_name(cfg: DictConfig, choices: Mapping[str, str] | None = None) -> str:
    """``train.run_name`` or ``<encoder option>-<map.tag>-<curriculum.name>-s<seed>``."""
    if cfg.train.get("run_name"):
        return str(cfg.train.run_name)
    encoder = (choices or {}).get("encoder") or str(cfg.encoder._target_).rsplit(".", 1)[-1].lower()
    return f"{encoder}-{cfg.map.tag}-{cfg.curriculum.name}-s{cfg.seed}"


def unique_run_dir(root: Path, name: str) -> Path:
    """``root/name`` or, if that exists (finished or not), the first free ``root/name-<k>``."""
    path, k = root / name, 1
    while path.exists():
        path, k = root / f"{name}-{k}", k + 1
    return path


def rsl_rl_config(cfg: DictConfig) -> dict[str, Any]:
    """The rsl-rl runner dict: ``train.runner`` plus the logger, resolved into plain containers."""
    train_cfg = OmegaConf.to_container(cfg.train.runner, resolve=True)
    train_cfg["logger"] = OmegaConf.to_container(cfg.logger, resolve=True)  # type: ignore[index]
    return copy.deepcopy(train_cfg)  # type: ignore[return-value]


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    torch.manual_seed(seed)


def build_env(cfg: DictConfig, device: str):  # noqa: ANN201 - an rsl-rl VecEnv
    """The VecEnv of ``deltaloco.envs.make_env(cfg, device)``."""
    from deltaloco import envs

    if not hasattr(envs, "make_env"):
        raise RuntimeError(
            "deltaloco.envs has no make_env(cfg, device); the environment package is incomplete"
        )
    return envs.make_env(cfg, device)


def build_evaluator(cfg: DictConfig, env: Any, device: str):  # noqa: ANN201
    """``train.evaluator``'s target called with ``cfg``, ``env`` and ``device`` (a factory or class whose
    result is ``evaluator(policy=..., iteration=...) -> {terrain: SR}``); None if unset."""
    if cfg.train.get("evaluator") is None:
        return None
    # Partial first: passing cfg through instantiate would recursively instantiate its _target_ nodes.
    factory = hydra.utils.instantiate(cfg.train.evaluator, _partial_=True)
    return factory(cfg=cfg, env=env, device=device)


def train(
    cfg: DictConfig, *, choices: Mapping[str, str] | None = None, hydra_output: Path | None = None
) -> Path:
    """Train (or resume) one run; returns its run directory."""
    resume = cfg.get("resume")
    # The budget belongs to this invocation, not to the run: a resumed run takes the caller's.
    max_wall_s = cfg.train.get("max_wall_s")
    if resume:
        run_dir = Path(str(resume)).resolve()
        if not (run_dir / "config.yaml").is_file():
            raise FileNotFoundError(f"resume={resume}: not a run directory (no config.yaml)")
        status = read_status(run_dir / "status.json")
        if status.get("state") == "finished":
            raise ValueError(
                f"resume={resume}: the run is finished and is never overwritten; start a new run"
            )
        cfg = OmegaConf.load(run_dir / "config.yaml")  # type: ignore[assignment]
        checkpoint, ckpt_it = latest_checkpoint(run_dir)
        metrics = MetricsTable(run_dir / "metrics.csv", keep_upto=ckpt_it)
        status.update(state="running", resumed_from=str(checkpoint.relative_to(run_dir)))
    else:
        root = Path(str(cfg.train.runs_dir)).resolve()
        run_dir = unique_run_dir(root, run_name(cfg, choices))
        run_dir.mkdir(parents=True)
        OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
        if hydra_output is not None and (hydra_output / ".hydra").is_dir():
            shutil.copytree(hydra_output / ".hydra", run_dir / ".hydra")
        metrics = MetricsTable(run_dir / "metrics.csv")
        checkpoint, ckpt_it = None, -1
        status = {"state": "running", "iteration": -1, "started": time.strftime("%Y-%m-%dT%H:%M:%S")}

    device = resolve_device(str(cfg.device))
    status.update(run_name=run_dir.name, device=device, device_name=device_name(device), commit=git_commit())
    write_status(run_dir / "status.json", status)
    _seed_everything(int(cfg.seed) + max(ckpt_it + 1, 0))

    env = build_env(cfg, device)
    runner = DeltaRunner(
        env,
        rsl_rl_config(cfg),
        run_dir=run_dir,
        device=device,
        status=status,
        metrics=metrics,
        evaluator=build_evaluator(cfg, env, device),
        eval_interval=int(cfg.train.eval_interval),
        print_every=int(cfg.train.print_every),
        max_wall_s=max_wall_s,
    )
    runner.add_git_repo_to_log(__file__)
    if checkpoint is not None:
        runner.load(str(checkpoint))
        runner.current_learning_iteration = ckpt_it + 1
        steps = [r.get("env_steps") for r in metrics.rows if r.get("env_steps")]
        runner.logger.env_steps_offset = int(float(steps[-1])) if steps else 0  # type: ignore[attr-defined]
    remaining = int(cfg.train.max_iterations) - runner.current_learning_iteration
    print(
        f"[deltaloco.train] run {run_dir} on {device}: {remaining} iterations, {env.num_envs} envs",
        flush=True,
    )
    if remaining > 0:
        try:
            runner.learn(remaining, init_at_random_ep_len=bool(cfg.train.init_at_random_ep_len))
        except WallBudgetReached as stop:
            if runner.logger.writer is not None:
                runner.logger.stop_logging_writer()
            status.update(state="stopped", stopped=time.strftime("%Y-%m-%dT%H:%M:%S"), reason=str(stop))
            write_status(run_dir / "status.json", status)
            print(f"[deltaloco.train] {stop}; continue with: resume={run_dir}", flush=True)
            return run_dir
    status.update(state="finished", finished=time.strftime("%Y-%m-%dT%H:%M:%S"))
    write_status(run_dir / "status.json", status)
    return run_dir


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    hc = HydraConfig.get()
    train(cfg, choices=dict(hc.runtime.choices), hydra_output=Path(hc.runtime.output_dir))


if __name__ == "__main__":
    main()
