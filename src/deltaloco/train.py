"""``python -m deltaloco.train encoder=delta map=high``: train one policy with rsl-rl PPO.

Checks the config (:func:`deltaloco.validate.check_train_config`: a bad value is one line and exit status 2,
before anything is built or written), builds the env (``deltaloco.envs.make_env(cfg, device)``) and the
rsl-rl runner (:class:`DeltaRunner`, with :class:`SmoothPPO` and the :class:`TerrainModel` actor/critic),
and only then writes the run directory ``<train.runs_dir>/<name>/`` (:class:`deltaloco.rundir.RunDir`:
``config.yaml``, ``metrics.csv``, ``checkpoints/``, ``status.json``, ``.hydra/``; docs/architecture.md,
docs/training.md). ``resume=<run dir>`` continues an unfinished run from its newest checkpoint that loads
(a truncated one is named and skipped), with the run's stored config; nothing is recorded until training
restarts, and a finished run is never written to. Every way a run ends leaves ``status.json`` truthful:
``finished``, ``stopped`` (budget, Ctrl-C), ``interrupted`` (a second Ctrl-C), ``failed`` (an error); a
new run that ends before its first iteration leaves no directory behind.

``train.if_exists`` says what happens when ``<runs_dir>/<name>`` already exists (see :func:`plan_run`):
``new`` (default) starts a new run beside it with a ``-<k>`` suffix; ``skip_or_resume`` (the sweeps,
docs/sweeps.md) skips a finished run, resumes an unfinished one from its latest checkpoint and refuses a
directory whose stored config differs from the composed one, so re-running a sweep is safe.

Multi-GPU: launched by ``torchrun`` (``WORLD_SIZE`` > 1), every rank trains on ``cuda:<LOCAL_RANK>``
through rsl-rl's own multi-GPU support; only rank 0 writes the run directory.
"""

from __future__ import annotations

import gc
import os
import random
import socket
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
import hydra.utils
import torch
from omegaconf import DictConfig, OmegaConf

from deltaloco.cli import usage_exit
from deltaloco.config import (
    ENCODER_EXECUTION_KEYS,
    UsageError,
    conf_dir,
    resolve_execution,
    rsl_rl_config,
    usable_device,
)
from deltaloco.console import quiet_stdout, set_library_verbosity
from deltaloco.provenance import device_name, git_commit, machine_id
from deltaloco.rl.plan import (
    IF_EXISTS,
    RunConflict,
    RunPlan,
    config_diff,
    follower_plan,
    plan_run,
    resume_plan,
    run_name,
    unique_run_dir,
)
from deltaloco.rl.runner import DeltaRunner, StopRequested, TrainingStopped, stop_on_signals
from deltaloco.rundir import CheckpointError, RunDir, record_segment
from deltaloco.validate import check_train_config

__all__ = [
    "IF_EXISTS",
    "RunConflict",
    "RunPlan",
    "config_diff",
    "plan_run",
    "rsl_rl_config",
    "run_name",
    "train",
    "unique_run_dir",
]

MATMUL_PRECISIONS = ("highest", "high", "medium")
"""Valid ``train.matmul_precision`` values (``torch.set_float32_matmul_precision``)."""


def set_matmul_precision(value: str) -> None:
    """``torch.set_float32_matmul_precision(value)``; ``UsageError`` lists the valid values."""
    if value not in MATMUL_PRECISIONS:
        raise UsageError(f"unknown train.matmul_precision {value!r}; valid values: {list(MATMUL_PRECISIONS)}")
    torch.set_float32_matmul_precision(value)


RANK_SEED_STRIDE = 1_000_003
"""Rank ``r`` seeds its RNGs with ``seed + next_iteration + r * stride``: distinct streams per rank
(iterations stay far below the stride)."""


@dataclass(frozen=True)
class DistEnv:
    """The torchrun process layout (``WORLD_SIZE``, ``RANK``, ``LOCAL_RANK``; 1, 0, 0 without torchrun)."""

    world_size: int = 1
    rank: int = 0
    local_rank: int = 0

    @classmethod
    def from_environ(cls) -> DistEnv:
        env = os.environ
        return cls(
            int(env.get("WORLD_SIZE", "1")), int(env.get("RANK", "0")), int(env.get("LOCAL_RANK", "0"))
        )

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def learner_device(device: str, dist: DistEnv, *, cuda_devices: int | None = None) -> str:
    """The torch device of this process: ``usable_device(device)`` in one process; under torchrun
    ``cuda:<LOCAL_RANK>``, because rsl-rl 5.5.1 joins the process group with the nccl backend only and
    requires exactly that device (so multi-process training on the CPU is not possible).

    Args:
        device: ``cfg.device`` (``auto``, ``cpu``, ``cuda``, ``cuda:<i>``).
        dist: the process layout.
        cuda_devices: visible CUDA devices (default ``torch.cuda.device_count()``).
    """
    if dist.world_size <= 1:
        return usable_device(device, cuda_devices=cuda_devices)
    count = torch.cuda.device_count() if cuda_devices is None else cuda_devices
    want = f"cuda:{dist.local_rank}"
    if count == 0:
        raise RuntimeError(
            f"multi-process training (WORLD_SIZE={dist.world_size}) needs CUDA: rsl-rl joins the process "
            "group with the nccl backend and trains rank r on cuda:<LOCAL_RANK>. On the CPU, train in one "
            "process (without torchrun)."
        )
    if device not in ("auto", "cuda", want):
        raise UsageError(
            f"device={device!r} under torchrun (LOCAL_RANK={dist.local_rank}); valid: auto, cuda or {want} "
            "(each rank trains on its own cuda:<LOCAL_RANK>)"
        )
    if dist.local_rank >= count:
        raise RuntimeError(f"LOCAL_RANK={dist.local_rank} but only {count} CUDA device(s) are visible")
    return want


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    torch.manual_seed(seed)


def build_env(cfg: DictConfig, device: str, cuda_graph: str | None = None):  # noqa: ANN201 - an rsl-rl VecEnv
    """The VecEnv of ``deltaloco.envs.make_env(cfg, device)`` (``cuda_graph``: this invocation's
    ``env.cuda_graph``, None: the config's)."""
    from deltaloco import envs

    if not hasattr(envs, "make_env"):
        raise RuntimeError(
            "deltaloco.envs has no make_env(cfg, device); the environment package is incomplete"
        )
    return envs.make_env(cfg, device, cuda_graph=cuda_graph)


def build_evaluator(cfg: DictConfig, env: Any, device: str):  # noqa: ANN201
    """``train.evaluator``'s target called with ``cfg``, ``env`` and ``device`` (a factory or class whose
    result is ``evaluator(policy=..., iteration=...) -> {terrain: SR}``); None if unset."""
    if cfg.train.get("evaluator") is None:
        return None
    # Partial first: passing cfg through instantiate would recursively instantiate its _target_ nodes.
    factory = hydra.utils.instantiate(cfg.train.evaluator, _partial_=True)
    return factory(cfg=cfg, env=env, device=device)


def with_invocation_options(stored: DictConfig, command: DictConfig) -> DictConfig:
    """A resumed run's stored config with the resuming command's encoder execution options
    (``encoder.sampler``, ``encoder.attention``: how, not what, the encoder computes), set in ``encoder``
    and in every ``train.runner.*.encoder_cfg``, where both configs build the same encoder class;
    otherwise ``stored`` unchanged."""
    target = OmegaConf.select(stored, "encoder._target_")
    if target is None or target != OmegaConf.select(command, "encoder._target_"):
        return stored
    options = {
        k: v for k in ENCODER_EXECUTION_KEYS if (v := OmegaConf.select(command, f"encoder.{k}")) is not None
    }
    if not options:
        return stored
    patch: dict[str, Any] = {"encoder": options}
    runner = OmegaConf.select(stored, "train.runner") or {}
    models = {
        k: {"encoder_cfg": options}
        for k, v in runner.items()
        if isinstance(v, DictConfig) and "encoder_cfg" in v
    }
    if models:
        patch["train"] = {"runner": models}
    return OmegaConf.merge(stored, patch)  # type: ignore[return-value]


@dataclass(frozen=True)
class HydraRecord:
    """What Hydra knows of the command (saved as ``<run>/.hydra/`` for a new run)."""

    hydra_cfg: DictConfig
    task_cfg: DictConfig
    overrides: tuple[str, ...]


@dataclass(frozen=True)
class Invocation:
    """The values that belong to this command, not to the run: a resumed run takes the caller's."""

    max_wall_s: float | None
    compile_mode: str | None
    compile_scope: str
    cuda_graph: str | None
    verbose: bool

    @classmethod
    def of(cls, cfg: DictConfig) -> Invocation:
        return cls(
            max_wall_s=cfg.train.get("max_wall_s"),
            compile_mode=cfg.train.get("compile"),
            compile_scope=str(cfg.train.get("compile_scope") or "encoder"),
            cuda_graph=cfg.env.get("cuda_graph") if "env" in cfg else None,
            verbose=bool(cfg.train.get("verbose", False)),
        )


class Interrupted(KeyboardInterrupt):
    """Ctrl-C ended the command; ``message`` says what the run directory holds."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


def _say(message: str) -> None:
    print(f"[deltaloco.train] {message}", flush=True)


def train(
    cfg: DictConfig, *, choices: Mapping[str, str] | None = None, hydra_record: HydraRecord | None = None
) -> Path:
    """Train, resume or (``train.if_exists=skip_or_resume``, finished) skip one run; returns its run
    directory. Under torchrun only rank 0 writes it; every rank returns the same path.

    Raises:
        UsageError: a bad config value, run directory or checkpoint (nothing is written).
        Interrupted: Ctrl-C; the message says what was kept.
    """
    dist = DistEnv.from_environ()
    check_train_config(cfg, choices=choices)  # before any disk access or build: a bad value writes nothing
    device = learner_device(str(cfg.device), dist)
    call = Invocation.of(cfg)
    command = cfg
    resume = cfg.get("resume")
    if resume:
        plan, cfg = resume_plan(str(resume))
    elif dist.is_main:
        plan = plan_run(cfg, choices)
        if plan.action == "resume":
            cfg = RunDir(plan.run_dir).config()
    else:
        plan = follower_plan(cfg, choices)
        if plan.action == "resume":
            cfg = RunDir(plan.run_dir).config()
    if plan.action == "skip":
        _say(f"skip {plan.run_dir}: {plan.reason}")
        return plan.run_dir
    if plan.action == "resume":
        cfg = with_invocation_options(cfg, command)
        check_train_config(cfg)  # the stored config (written by an older commit, perhaps)
    if dist.is_main:
        for ckpt, reason in plan.rejected:
            _say(f"skipping {ckpt.name} of {plan.run_dir.name}: {reason}")
        if plan.checkpoint is not None and plan.rejected:
            _say(f"resuming from {plan.checkpoint.name}, the newest checkpoint that loads")
    set_matmul_precision(str(cfg.train.get("matmul_precision", "highest")))
    try:
        return _run_planned(plan, cfg, dist, device, call, hydra_record)
    finally:
        if dist.world_size > 1 and torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()
        # The runner and its logger reference each other: collect them now, so that the next job of a
        # multirun (same process) gets their memory back.
        gc.collect()
        if torch.cuda.is_available():
            torch.cuda.empty_cache()


def _parameters(model: torch.nn.Module) -> str:
    return f"{type(model).__name__} ({sum(p.numel() for p in model.parameters()):,} parameters)"


def _run_planned(
    plan: RunPlan,
    cfg: DictConfig,
    dist: DistEnv,
    device: str,
    call: Invocation,
    hydra_record: HydraRecord | None,
) -> Path:
    """Build env and runner and load the checkpoint (nothing written yet), then open the run's records
    (:func:`_open_records`) and train (:func:`_learn`)."""
    ckpt_it = plan.checkpoint_iteration
    _seed_everything(int(cfg.seed) + max(ckpt_it + 1, 0) + RANK_SEED_STRIDE * dist.rank)
    set_library_verbosity(call.verbose)
    unchanged = "nothing was written" if plan.action == "new" else f"{plan.run_dir} is unchanged"
    try:
        env = build_env(cfg, device, call.cuda_graph)
        with quiet_stdout(not call.verbose):  # rsl-rl prints the observation sets and both models
            runner = DeltaRunner(
                env,
                rsl_rl_config(cfg),
                run_dir=plan.run_dir,
                device=device,
                evaluator=build_evaluator(cfg, env, device) if dist.is_main else None,
                eval_interval=int(cfg.train.eval_interval),
                print_every=int(cfg.train.print_every),
                max_wall_s=call.max_wall_s,
                compile_mode=call.compile_mode,
                compile_scope=call.compile_scope,
            )
        if not call.verbose and dist.is_main:
            _say(f"actor {_parameters(runner.alg.actor)}, critic {_parameters(runner.alg.critic)}")
        if plan.checkpoint is not None:
            runner.load(str(plan.checkpoint.path))
            runner.current_learning_iteration = ckpt_it + 1
    except KeyboardInterrupt:
        raise Interrupted(f"interrupted before training started: {unchanged}") from None
    except RuntimeError as err:
        if plan.checkpoint is None or "state_dict" not in str(err):
            raise
        raise CheckpointError.mismatch(plan.checkpoint.path, err) from None
    status = _open_records(plan, cfg, dist, runner, device, call, hydra_record) if dist.is_main else {}
    return _learn(runner, cfg, dist, plan, status)


def _open_records(
    plan: RunPlan,
    cfg: DictConfig,
    dist: DistEnv,
    runner: DeltaRunner,
    device: str,
    call: Invocation,
    hydra_record: HydraRecord | None,
) -> dict[str, Any]:
    """Rank 0, once training is about to start: create the run directory (new run) or record the resume
    (metrics after the checkpoint dropped, a new segment), and hand the records to the runner."""
    run = RunDir(plan.run_dir)
    ckpt_it = plan.checkpoint_iteration
    if plan.checkpoint is not None:
        metrics = run.metrics_table(keep_upto=ckpt_it)
        status = run.status()
        status.update(state="running", resumed_from=plan.checkpoint.name)
        status.pop("error", None)
        if plan.rejected:
            status["skipped_checkpoints"] = [{"file": c.name, "reason": r} for c, r in plan.rejected]
        runner.logger.env_steps_offset = metrics.last_env_steps()  # type: ignore[attr-defined]
    else:
        status = run.create(cfg, exist_ok=plan.action == "restart")
        metrics = run.metrics_table()
        if hydra_record is not None:
            run.save_hydra(hydra_record.hydra_cfg, hydra_record.task_cfg, hydra_record.overrides)
    here = {
        "device": device,
        "device_name": device_name(device),
        "commit": git_commit(),
        "host": socket.gethostname(),
        "machine": machine_id(),
        "world_size": dist.world_size,
        # the mode the env runs ("auto" resolved), not the requested one (that is in config.yaml)
        "cuda_graph": str(
            getattr(runner.env, "cuda_graph_mode", None)
            or (call.cuda_graph if call.cuda_graph is not None else cfg.env.get("cuda_graph"))
        ),
    }
    for key in ENCODER_EXECUTION_KEYS:  # iteration times depend on them ("auto" resolved)
        if OmegaConf.select(cfg, f"encoder.{key}") is not None:
            here[key] = resolve_execution(str(cfg.encoder[key]), device)
    record_segment(status, first_iteration=max(ckpt_it + 1, 0), fields=here)
    status.update(run_name=run.name, pid=os.getpid(), **here)
    run.write_status(status)
    runner.open_records(status=status, metrics=metrics)
    return status


def _learn(
    runner: DeltaRunner, cfg: DictConfig, dist: DistEnv, plan: RunPlan, status: dict[str, Any]
) -> Path:
    run_dir, checkpoint = plan.run_dir, plan.checkpoint
    if dist.world_size > 1:
        # Every rank must start from the checkpoint rank 0 chose (see _follower_plan); rank 0's run
        # directory (it may carry a -<k> suffix) is the one every rank reports.
        mine = None if checkpoint is None else checkpoint.path.name
        shared = [str(run_dir), mine]
        torch.distributed.broadcast_object_list(shared, src=0)
        if shared[1] != mine:
            raise RuntimeError(f"rank {dist.rank} found checkpoint {mine}, rank 0 {shared[1]} in {run_dir}")
        run_dir = Path(shared[0])
    run = RunDir(run_dir)
    runner.add_git_repo_to_log(__file__)
    remaining = int(cfg.train.max_iterations) - runner.current_learning_iteration
    if dist.is_main:
        _say(
            f"run {run_dir} on {runner.device} (rank {dist.rank}/{dist.world_size}): "
            f"{remaining} iterations, {runner.env.num_envs} envs"
        )
    created = plan.checkpoint is None and plan.action == "new"
    try:
        if remaining > 0:
            # A new env starts every episode at step 0; a resumed run would otherwise have all of them
            # time out together, unlike the run it continues (the env's method, not rsl-rl's flag, which
            # replaces the buffer a captured CUDA graph holds).
            randomize = checkpoint is not None or bool(cfg.train.init_at_random_ep_len)
            own = getattr(runner.env, "randomize_episode_phase", None)
            if randomize and own is not None:
                own()
            with stop_on_signals(runner):
                runner.learn(remaining, init_at_random_ep_len=randomize and own is None)
    except TrainingStopped as stop:
        _stop_writer(runner)
        if dist.is_main:
            run.mark(status, "stopped", reason=str(stop))
            _say(f"{stop}; continue with: resume={run_dir}")
            _print_next_steps(run)
        if isinstance(stop, StopRequested):
            raise SystemExit(130) from None  # an interrupted sweep must not go on to its next job
        return run_dir
    except KeyboardInterrupt:
        _stop_writer(runner)
        message = "interrupted mid-iteration"
        if dist.is_main:  # aborted mid-iteration: only the last checkpoint is kept
            if created and run.abandon(status, "interrupted"):
                message = f"interrupted before its first iteration: removed {run_dir} (nothing was trained)"
            else:
                run.mark(status, "interrupted")
                message = f"interrupted mid-iteration: {run.describe()}; continue with: resume={run_dir}"
        raise Interrupted(message) from None
    except Exception as err:
        _stop_writer(runner)
        if dist.is_main:
            error = f"{type(err).__name__}: {str(err).strip().splitlines()[0] if str(err).strip() else ''}"
            if created and run.abandon(status, error):
                _say(f"failed before its first iteration: removed {run_dir} (nothing was trained)")
            else:
                run.mark(status, "failed", error=error)
                _say(f"failed: {run.describe()}")
        raise
    if dist.is_main:
        run.mark(status, "finished")
        _say(f"finished: {run.describe()}")
        _print_next_steps(run)
    return run_dir


def _stop_writer(runner: DeltaRunner) -> None:
    """Close the external log writer of a run that ends early (a W&B run is finished, its files kept)."""
    if runner.logger.writer is not None:
        try:
            runner.logger.stop_logging_writer()
        except Exception as err:  # noqa: BLE001 - the run's own end matters more than the writer's
            _say(f"the log writer did not close cleanly: {err}")


def _print_next_steps(run: RunDir) -> None:
    for line in run.next_steps():
        print(line, flush=True)


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    record = HydraRecord(hydra_cfg=hc, task_cfg=cfg, overrides=tuple(hc.overrides.task))
    try:
        train(cfg, choices=dict(hc.runtime.choices), hydra_record=record)
    except UsageError as err:
        if hc.mode == RunMode.MULTIRUN:
            raise  # Hydra reports the failed job and the sweep's other jobs still run
        raise usage_exit("python -m deltaloco.train", err) from None
    except KeyboardInterrupt as stop:
        print(f"[deltaloco.train] {getattr(stop, 'message', 'interrupted')}", file=sys.stderr, flush=True)
        raise SystemExit(130) from None


if __name__ == "__main__":
    main()
