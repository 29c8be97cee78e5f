"""rsl-rl's ``OnPolicyRunner`` writing our run directory (docs/architecture.md "Run directory").

``learn()`` is rsl-rl's own loop. Two thin overrides hook into it:

- the logger (:class:`RunLogger`, an rsl-rl ``Logger``) turns every iteration into one ``metrics.csv`` row,
  a progress line, log-writer scalars and ``status.json``, and runs the periodic evaluation;
- ``save``/``load`` put checkpoints in ``<run>/checkpoints/model_<it>.pt`` with the curriculum state.

The run directory (:class:`deltaloco.rundir.RunDir`) is not touched until :meth:`DeltaRunner.open_records`
hands the runner its ``status.json`` and ``metrics.csv``: building a runner writes nothing.

Multi-GPU (torchrun, rsl-rl's own support): every rank runs the same loop on its own GPU; only rank 0
writes the run directory (metrics, status, checkpoints) and evaluates, and rank 0's clock (and rank 0's
stop request) decides an early stop so that all ranks leave after the same iteration.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils.logger import Logger

from deltaloco.models.terrain_model import compile_models
from deltaloco.rl.logging import Progress, ResourceProbe, progress_line
from deltaloco.rundir import MetricsTable, RunDir


class TrainingStopped(Exception):  # noqa: N818 - a control-flow signal, not an error
    """Raised after the checkpoint of the iteration at which training stopped early; the run stays
    resumable with ``resume=<run dir>``."""

    def __init__(self, iteration: int, reason: str) -> None:
        super().__init__(f"{reason} after iteration {iteration}")
        self.iteration = iteration
        self.reason = reason


class WallBudgetReached(TrainingStopped):
    """The last iteration that fit into ``train.max_wall_s`` is checkpointed."""

    def __init__(self, iteration: int) -> None:
        super().__init__(iteration, "wall-clock budget reached")


class StopRequested(TrainingStopped):
    """A stop was requested (:meth:`DeltaRunner.request_stop`, e.g. Ctrl-C); the iteration that was
    running when it came is finished and checkpointed."""

    def __init__(self, iteration: int, why: str) -> None:
        super().__init__(iteration, f"stop requested ({why})")


class NonFiniteModelError(RuntimeError):
    """The actor's or critic's parameters are not finite at a checkpoint: nothing is saved (a NaN that
    reached the update between two of the env's periodic checks must not become the latest checkpoint)."""


Evaluator = Callable[..., Mapping[str, float]]
"""``evaluator(policy=actor, iteration=it) -> {terrain_name: stage-10 success rate in [0, 1]}``."""


def _mean(values: list[torch.Tensor | float]) -> float:
    flat = [torch.as_tensor(v, dtype=torch.float32).reshape(-1).cpu() for v in values]
    return float(torch.cat(flat).mean()) if flat else float("nan")


class RunLogger(Logger):
    """rsl-rl ``Logger`` whose ``log`` writes ``metrics.csv`` / ``status.json`` and prints one line."""

    def __init__(self, *, runner: DeltaRunner, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        # rsl-rl would diff the repository around its own install; only ours is of interest.
        self.git_status_repos = []
        self.runner = runner
        self.metrics: MetricsTable | None = None  # set by DeltaRunner.open_records (rank 0)
        self.status: dict[str, Any] = {}
        self.progress: Progress | None = None
        self.env_steps_offset = 0  # env steps before this process (resume)
        self._reward_sum = torch.zeros((), device=self.device)
        self._reward_steps = 0
        # ended episodes this iteration: (sum of returns, sum of lengths [steps], count), on the device
        self._ended = torch.zeros(3, dtype=torch.float64, device=self.device)
        self.resources = ResourceProbe(self.device)  # host and device-memory columns of each row

    def init_logging_writer(self) -> None:
        """rsl-rl's writer set-up; a writer that can say where its files go (``record()``: W&B's offline
        folder and sync command, or its URL) has that put in ``status.json`` as ``log_writer``."""
        super().init_logging_writer()
        record = getattr(self.writer, "record", None)
        if callable(record) and self.runner.is_main and self.metrics is not None:
            self.status["log_writer"] = record()
            self.runner.run.write_status(self.status)
            line = self.status["log_writer"].get("message")
            if line:
                print(f"[deltaloco.train] {line}", flush=True)

    def process_env_step(self, rewards, dones, extras, intrinsic_rewards=None) -> None:  # noqa: ANN001
        """rsl-rl's per-step bookkeeping without its host syncs: rsl-rl's logger gathers the ended
        episodes' returns with ``nonzero`` and ``.cpu()`` every policy step, which makes the host wait for
        the device each step of the rollout. Here the ended episodes' returns, lengths and count are summed
        on the device by mask and read once per iteration in :meth:`log` (``episode_reward`` and
        ``episode_length``: the means over the episodes that ended in the iteration)."""
        if "episode" in extras:
            self.ep_extras.append(extras["episode"])
        elif "log" in extras:
            self.ep_extras.append(extras["log"])
        total = rewards if intrinsic_rewards is None else rewards + intrinsic_rewards
        self.cur_reward_sum += total
        self.cur_episode_length += 1
        done = dones.reshape(-1) > 0
        ended = torch.stack((self.cur_reward_sum, self.cur_episode_length, torch.ones_like(total)))
        self._ended += torch.where(done, ended, 0.0).sum(-1, dtype=torch.float64)
        self.cur_reward_sum.masked_fill_(done, 0.0)
        self.cur_episode_length.masked_fill_(done, 0.0)
        self._reward_sum += rewards.float().mean()
        self._reward_steps += 1

    def _start_iteration(self) -> None:
        """Empty the per-iteration statistics (episode extras, reward sum, ended episodes)."""
        self.ep_extras.clear()
        self._reward_sum.zero_()
        self._ended.zero_()
        self._reward_steps = 0

    def log(
        self,
        it: int,
        start_it: int,
        total_it: int,
        collect_time: float,
        learn_time: float,
        loss_dict: dict,
        learning_rate: float,
        action_std: torch.Tensor,
        rnd_weight: float | None,
        **_: Any,
    ) -> None:
        runner = self.runner
        stop = runner.stop_reason() if it < total_it - 1 else None
        if not runner.is_main:
            # Ranks > 0 keep no records; their statistics only feed the shared gradient.
            self._start_iteration()
            if stop is not None:
                raise runner.stop_exception(it, stop)
            return
        if self.progress is None or self.progress.total != total_it:
            self.progress = Progress(total_it, first=start_it)
        steps = self.cfg["num_steps_per_env"] * self.num_envs * self.gpu_world_size
        self.tot_timesteps += steps
        iter_time = collect_time + learn_time
        ended_reward, ended_length, ended = self._ended.tolist()
        row: dict[str, Any] = {
            "iteration": it,
            "env_steps": self.env_steps_offset + self.tot_timesteps,
            "time_collect_s": collect_time,
            "time_learn_s": learn_time,
            "time_iter_s": iter_time,
            "steps_per_s": steps / max(iter_time, 1e-9),
            "learning_rate": learning_rate,
            "action_std": float(action_std.detach().mean()),
            "reward_per_step": float(self._reward_sum) / max(self._reward_steps, 1),
            "episode_reward": ended_reward / ended if ended else None,
            "episode_length": ended_length / ended if ended else None,
        }
        row.update({f"loss/{k}": float(v) for k, v in loss_dict.items()})
        row.update(self.resources.row())  # collect + learn of this iteration (before any evaluation)
        keys = dict.fromkeys(k for ep in self.ep_extras for k in ep)
        for key in keys:
            name = key.lstrip("/") if "/" in key else f"episode/{key}"
            row[name] = _mean([ep[key] for ep in self.ep_extras if key in ep])
        curriculum = getattr(runner.env, "curriculum", None)
        if curriculum is not None:
            row.update({k: float(v) for k, v in curriculum.metrics().items()})
        evaluated = runner.evaluator is not None and (it + 1) % runner.eval_interval == 0
        checkpointed = it % self.cfg["save_interval"] == 0 or it == total_it - 1 or stop is not None
        row["evaluated"] = evaluated
        row["checkpointed"] = checkpointed
        if evaluated:
            start = time.time()
            result = runner.evaluate(it)
            row["time_eval_s"] = time.time() - start
            row.update({f"eval_sr/{k}": float(v) for k, v in result.items()})
            finite = [float(v) for v in result.values() if math.isfinite(float(v))]
            row["eval_mean_sr"] = sum(finite) / len(finite) if finite else None
        self.metrics.append(row)  # type: ignore[union-attr] - set on rank 0
        if self.writer is not None:
            for key, value in row.items():
                if isinstance(value, (int, float)) and not isinstance(value, bool) and key != "iteration":
                    self.writer.add_scalar(key, value, it)
        self.progress.add(iter_time, plain=not (evaluated or checkpointed), iteration=it)
        self.status.update(
            state="running",
            iteration=it,
            total_iterations=total_it,
            env_steps=row["env_steps"],
            mean_iteration_s=self.progress.mean_iteration_s(),
            updated=time.strftime("%Y-%m-%dT%H:%M:%S"),
        )
        runner.run.write_status(self.status)
        if (it - start_it) % runner.print_every == 0 or it == total_it - 1:
            types = list(getattr(curriculum, "terrain_types", ()))
            print(progress_line(row, total_it, self.progress.eta(it), types), flush=True)
        self._start_iteration()
        if stop is not None:
            runner.save(str(runner.run.checkpoint_path(it)))
            raise runner.stop_exception(it, stop)


class DeltaRunner(OnPolicyRunner):
    """``OnPolicyRunner`` writing ``run_dir`` (see module docstring).

    Args:
        env: the rsl-rl VecEnv (may expose ``curriculum``: a :class:`deltaloco.curriculum.StageCurriculum`).
        train_cfg: rsl-rl runner config (a private deep copy is made).
        run_dir: the run directory (it need not exist yet: nothing is written before :meth:`open_records`).
        device: torch device of the learner.
        evaluator: optional :data:`Evaluator`, called every ``eval_interval`` iterations.
        print_every: progress line every this many iterations.
        max_wall_s: optional wall-clock budget [s]; when an iteration ends past it, the runner checkpoints
            and raises :class:`WallBudgetReached` (the run stays resumable with ``resume=<run dir>``).
            :meth:`request_stop` (Ctrl-C in ``deltaloco.train``) does the same after the current iteration
            and raises :class:`StopRequested`.
        compile_mode: ``torch.compile`` mode (``train.compile``; None: eager). Checkpoints are the same
            either way.
        compile_scope: what is compiled (``train.compile_scope``): ``encoder`` (the terrain encoder) or
            ``model`` (the encoder and both MLP heads); :func:`~deltaloco.models.terrain_model.compile_models`.
    """

    def __init__(
        self,
        env: VecEnv,
        train_cfg: dict,
        *,
        run_dir: Path,
        device: str,
        evaluator: Evaluator | None = None,
        eval_interval: int = 50,
        print_every: int = 1,
        max_wall_s: float | None = None,
        compile_mode: str | None = None,
        compile_scope: str = "encoder",
    ) -> None:
        import copy

        if eval_interval < 1 or print_every < 1:
            raise ValueError(
                f"eval_interval and print_every must be >= 1, got {eval_interval}, {print_every}"
            )
        super().__init__(env, copy.deepcopy(train_cfg), log_dir=str(run_dir), device=device)
        if compile_mode is not None:
            compile_models(self.alg.actor, self.alg.critic, mode=compile_mode, scope=compile_scope)
        self.run = RunDir(run_dir)
        self.run_dir = self.run.path
        if not self.is_main and evaluator is not None:
            raise ValueError("ranks > 0 run no evaluator: pass None")
        self.evaluator = evaluator
        self.eval_interval = int(eval_interval)
        self.print_every = int(print_every)
        # Stop (checkpointed, resumable) after the first iteration that ends past this many seconds.
        self.deadline = None if max_wall_s is None else time.monotonic() + float(max_wall_s)
        self.stop_request: str | None = (
            None  # set by request_stop (a signal handler), read after each iteration
        )
        self.logger = RunLogger(
            runner=self,
            log_dir=str(run_dir),
            cfg=self.cfg,
            env_cfg=self.env.cfg,
            num_envs=self.env.num_envs,
            is_distributed=self.is_distributed,
            gpu_world_size=self.gpu_world_size,
            gpu_global_rank=self.gpu_global_rank,
            device=self.device,
        )

    def open_records(self, *, status: dict[str, Any], metrics: MetricsTable) -> None:
        """Rank 0: the run's ``status.json`` content and ``metrics.csv`` writer, from now on updated every
        iteration (the run directory exists from here on)."""
        if not self.is_main:
            raise ValueError("ranks > 0 keep no records")
        self.logger.status = status  # type: ignore[attr-defined]
        self.logger.metrics = metrics  # type: ignore[attr-defined]

    @property
    def is_main(self) -> bool:
        """Rank 0 (or the only process): the one that writes the run directory."""
        return self.gpu_global_rank == 0

    def request_stop(self, why: str) -> None:
        """Ask the run to stop after the iteration in progress (checkpointed, resumable). Safe to call from
        a signal handler: it only sets a flag that the logger reads at the end of the iteration."""
        self.stop_request = why

    def stop_reason(self) -> str | None:
        """``"request"`` (a :meth:`request_stop` came), ``"budget"`` (``max_wall_s`` is spent) or None; under
        torchrun rank 0's answer, for all ranks."""
        code = 2.0 if self.stop_request is not None else 0.0
        if code == 0.0 and self.deadline is not None and time.monotonic() >= self.deadline:
            code = 1.0
        if self.is_distributed:
            flag = torch.tensor([code], device=self.device)
            torch.distributed.broadcast(flag, src=0)
            code = float(flag.item())
        return {0.0: None, 1.0: "budget", 2.0: "request"}[code]

    def stop_exception(self, iteration: int, reason: str) -> TrainingStopped:
        """The exception that ends ``learn`` after ``iteration`` for a :meth:`stop_reason` value."""
        if reason == "request":
            return StopRequested(iteration, self.stop_request or "requested on rank 0")
        return WallBudgetReached(iteration)

    def evaluate(self, iteration: int) -> Mapping[str, float]:
        """Run the evaluator on the deterministic actor; training mode is restored afterwards."""
        self.alg.eval_mode()
        try:
            with torch.inference_mode():
                return self.evaluator(policy=self.alg.get_policy(), iteration=iteration)  # type: ignore[misc]
        finally:
            self.alg.train_mode()

    def save(self, path: str, infos: dict | None = None) -> None:
        """Save ``checkpoints/model_<it>.pt`` (rsl-rl names the file; we pick the folder) with the curriculum
        (rank 0 only)."""
        if not self.is_main:
            return
        self._check_finite_parameters(Path(path).name)
        target = self.run.checkpoint_dir / Path(path).name
        target.parent.mkdir(parents=True, exist_ok=True)
        infos = dict(infos or {})
        curriculum = getattr(self.env, "curriculum", None)
        if curriculum is not None:
            infos["curriculum"] = curriculum.state_dict()
        super().save(str(target), infos)
        status = self.logger.status  # type: ignore[attr-defined]
        status["last_checkpoint"] = str(target.relative_to(self.run_dir))
        status["last_checkpoint_iteration"] = self.current_learning_iteration
        self.run.write_status(status)

    def _check_finite_parameters(self, name: str) -> None:
        """Raise :class:`NonFiniteModelError` naming the first non-finite parameter (one host sync)."""
        named = [
            (f"{role}.{n}", p)
            for role in ("actor", "critic")
            for n, p in getattr(self.alg, role).named_parameters()
        ]
        if bool(torch.stack([torch.isfinite(p).all() for _, p in named]).all()):
            return
        bad = next(n for n, p in named if not bool(torch.isfinite(p).all()))
        last = self.logger.status.get("last_checkpoint")  # type: ignore[attr-defined]
        raise NonFiniteModelError(
            f"not saving {name}: parameter {bad} is not finite (NaN/inf); the latest checkpoint is still "
            f"{last or 'none'}"
        )

    def load(
        self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None
    ):
        infos = super().load(path, load_cfg, strict, map_location or self.device)
        curriculum = getattr(self.env, "curriculum", None)
        if curriculum is not None and infos and "curriculum" in infos:
            curriculum.load_state_dict(infos["curriculum"])
        return infos


@contextlib.contextmanager
def stop_on_signals(runner: DeltaRunner, signals: tuple[str, ...] = ("SIGINT", "SIGTERM")) -> Iterator[None]:
    """While active, the first of ``signals`` asks ``runner`` to stop after the iteration in progress
    (:meth:`DeltaRunner.request_stop`: checkpointed, resumable); a second one aborts at once as the
    default handler would (KeyboardInterrupt for SIGINT). Off the main thread (where Python allows no
    handlers) it does nothing. The previous handlers come back on exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {name: signal.getsignal(getattr(signal, name)) for name in signals}

    def restore() -> None:
        for name, handler in previous.items():
            signal.signal(getattr(signal, name), handler)

    def handler(signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        if runner.stop_request is not None:  # the second one: stop now
            restore()
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            signal.raise_signal(signum)
            return
        runner.request_stop(name)
        print(
            f"\n[deltaloco.train] {name}: stopping after this iteration (checkpointed, resumable); "
            "send it again to abort now",
            file=sys.stderr,
            flush=True,
        )

    for name in signals:
        signal.signal(getattr(signal, name), handler)
    try:
        yield
    finally:
        restore()
