"""A checkpoint's rsl-rl runner on a fresh training env, for the analysis diagnostics.

:func:`checkpoint_runner` rebuilds the run's training env (its own ``config.yaml``, on ``envs``
environments and ``device``, eager physics) and a :class:`~deltaloco.rl.runner.DeltaRunner` around it in a
temporary directory, and loads the checkpoint's weights (not its curriculum state, which belongs to the
run's own number of envs). Nothing is written into the run directory and no external logger is opened.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf


@dataclass
class LoadedCheckpoint:
    """``ref``: the resolved checkpoint; ``cfg``: the run's config with ``envs``/``device`` merged in."""

    ref: Any
    cfg: DictConfig
    env: Any
    runner: Any


@contextmanager
def checkpoint_runner(
    target: str | Path,
    *,
    envs: int,
    device: str = "cpu",
    seed: int = 0,
    iteration: int | None = None,
    overrides: Sequence[str] = (),
) -> Iterator[LoadedCheckpoint]:
    """Yield the checkpoint's runner (see the module docstring). ``overrides`` (``key=value``, e.g.
    ``terrain.pit_depth=[0.05,1.0]``) are merged into a new config over the run's: the same policy on
    another env setting (the run directory is not touched).

    Raises:
        ValueError: ``envs`` < 1.
        FileNotFoundError: no such run directory / checkpoint (``RunDir.locate``).
        CheckpointError: the checkpoint does not load (a ValueError: one line naming the file).
    """
    from rsl_rl.runners import OnPolicyRunner

    from deltaloco.config import conf_dir, rsl_rl_config
    from deltaloco.console import quiet_stdout, set_library_verbosity
    from deltaloco.envs import make_env
    from deltaloco.rl.runner import DeltaRunner
    from deltaloco.rundir import RunDir, read_checkpoint

    if envs < 1:
        raise ValueError(f"envs must be a positive number of environments, got {envs}")
    run, ref = RunDir.locate(target, iteration=iteration)
    read_checkpoint(ref.path)  # before the simulator: a checkpoint that does not load fails in seconds
    cfg = run.config([*overrides, f"env.num_envs={envs}", f"device={device}"])
    torch.manual_seed(seed)
    # No external log writer: a diagnostic adds nothing to the run's wandb / tensorboard logs.
    cfg = OmegaConf.merge(
        cfg, {"logger": None}, {"logger": OmegaConf.load(conf_dir() / "logger" / "none.yaml")}
    )
    set_library_verbosity(False)
    env = make_env(cfg, device, cuda_graph="off")
    with tempfile.TemporaryDirectory() as tmp:
        with quiet_stdout():  # rsl-rl prints both models
            runner = DeltaRunner(
                env,
                rsl_rl_config(cfg),
                run_dir=Path(tmp),
                device=device,
                evaluator=None,
                eval_interval=int(cfg.train.eval_interval),
                print_every=1,
            )
        OnPolicyRunner.load(runner, str(ref.path), None, True, device)
        yield LoadedCheckpoint(ref=ref, cfg=cfg, env=env, runner=runner)


def checkpoint_options(cfg: DictConfig) -> dict[str, Any]:
    """The :func:`checkpoint_runner` arguments of a diagnostic's composed config
    (``conf/analysis/checkpoint.yaml``: run, iteration, envs, device, seed, ``set.*``)."""
    from deltaloco.cli import run_overrides

    return {
        "target": cfg.run,
        "envs": int(cfg.envs),
        "device": str(cfg.device),
        "seed": int(cfg.seed),
        "iteration": cfg.iteration,
        "overrides": run_overrides(cfg.set),
    }


def new_output(out: str | None) -> Path | None:
    """``out`` as a path, refused (UsageError) when it exists: a diagnostic's output is never overwritten."""
    from deltaloco.config import UsageError

    if out is None:
        return None
    path = Path(out)
    if path.exists():
        raise UsageError(f"out={path} exists; it is never overwritten: choose a new path")
    return path
