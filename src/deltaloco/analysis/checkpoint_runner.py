"""A checkpoint's rsl-rl runner on a fresh training env, for the analysis diagnostics.

:func:`checkpoint_runner` rebuilds the run's training env (its own ``config.yaml``, on ``envs``
environments and ``device``, eager physics) and a :class:`~deltaloco.rl.runner.DeltaRunner` around it in a
temporary directory, and loads the checkpoint's weights (not its curriculum state, which belongs to the
run's own number of envs). Nothing is written into the run directory and no external logger is opened.
"""

from __future__ import annotations

import argparse
import sys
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


def add_checkpoint_args(parser: argparse.ArgumentParser, *, out_help: str) -> None:
    """The options every checkpoint diagnostic takes: target, --iteration, --envs, --device, --seed, --out,
    --set."""
    parser.add_argument("target", help="a run directory (latest checkpoint) or a checkpoints/model_<it>.pt")
    parser.add_argument("--iteration", type=int, default=None, help="that checkpoint of the run directory")
    parser.add_argument("--envs", type=int, default=64, help="environments (default 64)")
    parser.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help=out_help)
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override the run's config for this diagnostic (repeatable), e.g. terrain.pit_depth=[0.05,1.0]",
    )


def existing_output(out: Path | None, prog: str) -> bool:
    """True (with ``<prog>: error: ...`` printed) when ``out`` exists: a diagnostic's output is never
    overwritten."""
    if out is not None and out.exists():
        print(f"{prog}: error: {out} exists; it is never overwritten: choose a new path", file=sys.stderr)
        return True
    return False
