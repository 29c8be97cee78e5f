"""The evaluation protocol: what is evaluated, seeding, the episode layout and the episode loop.

- :func:`resolve_checkpoint` / :func:`load_actor`: a run directory or checkpoint file -> the deterministic
  rsl-rl actor (rebuilt with rsl-rl's ``OnPolicyRunner`` from the run's own ``config.yaml``).
- :func:`seed_everything`: every evaluation seed fixes the torch/python generators, so the commands,
  frictions and observation noise the env draws are the same for every compared policy.
- :func:`episode_layout`: ``items x episodes`` episodes dealt to batches of ``num_envs`` parallel envs.
- :func:`run_first_episodes`: one episode per env, all in parallel; an episode ends when its
  :class:`EpisodeRule` says so (:class:`StageRule`, :class:`CourseRule`); per-step observers (e.g.
  :class:`AttentionRecorder`) see every step; :func:`episode_stats` summarises per-episode values.
"""

from __future__ import annotations

import contextlib
import io
import math
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import torch

from deltaloco.evaluation.attention import (
    gt_steppable_ratio,
    head_averaged_attention,
    read_bilinear,
    splat_bilinear,
    world_to_map,
)
from deltaloco.obs_layout import SUCCESS_DISTANCE
from deltaloco.rundir import RunDir


@dataclass(frozen=True)
class CheckpointRef:
    """A checkpoint of a run: ``run_dir/checkpoints/model_<iteration>.pt``."""

    run_dir: Path
    path: Path
    iteration: int


def resolve_checkpoint(target: str | Path, *, iteration: int | None = None) -> CheckpointRef:
    """A run directory (its latest checkpoint, or ``iteration``'s) or a ``model_<it>.pt`` file of one
    (:meth:`deltaloco.rundir.RunDir.locate`).

    Raises:
        FileNotFoundError: the path, the run's ``config.yaml`` or the checkpoint does not exist.
        ValueError: a file that is not named ``model_<it>.pt``.
    """
    run, ckpt = RunDir.locate(target, iteration=iteration)
    return CheckpointRef(run_dir=run.path, path=ckpt.path, iteration=ckpt.iteration)


def load_actor(cfg: Any, checkpoint: Path, env: Any, device: str) -> torch.nn.Module:
    """The run's actor (a ``TerrainModel``) with the checkpoint's weights, in eval mode on ``device``.

    rsl-rl's ``OnPolicyRunner`` builds actor, critic and algorithm exactly as training did (from
    ``train.runner``); only the actor's weights are loaded.
    """
    from rsl_rl.runners import OnPolicyRunner

    from deltaloco.config import rsl_rl_config

    # rsl-rl prints both models on construction; evaluation output stays readable without them.
    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(env, rsl_rl_config(cfg), log_dir=None, device=device)
    runner.load(str(checkpoint), load_cfg={"actor": True}, map_location=device)
    return runner.get_inference_policy(device)


def seed_everything(seed: int) -> None:
    """Seed python and torch (every device) with ``seed``; the env draws all its randomness from torch
    and the terrain generators use their own seeded numpy generators."""
    random.seed(seed)
    torch.manual_seed(seed)


def episode_layout(num_items: int, episodes: int, num_envs: int) -> list[torch.Tensor]:
    """Deal ``num_items * episodes`` episodes to batches of ``num_envs`` envs.

    Returns one ``(num_envs,) int64`` tensor per batch: the item index of each env's episode, -1 for idle
    envs of the last batch. Episode ``g`` (0-based, item-major) is item ``g // episodes``.
    """
    if num_items < 1 or episodes < 1 or num_envs < 1:
        raise ValueError(f"need num_items, episodes, num_envs >= 1; got {num_items}, {episodes}, {num_envs}")
    total = num_items * episodes
    out = []
    for start in range(0, total, num_envs):  # batches, not envs
        g = torch.arange(start, start + num_envs)
        out.append(torch.where(g < total, g // episodes, torch.full_like(g, -1)))
    return out


class EpisodeRule(Protocol):
    """When an evaluation episode ends and whether it succeeded."""

    def update(self, step: int, env: Any, done: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """After policy step ``step`` (0-based) with the env's ``done (N,)``: ``(ended (N,), success (N,))``."""
        ...


class StepObserver(Protocol):
    def before_step(self, step: int, obs: Any, env: Any, alive: torch.Tensor) -> None: ...

    def after_step(self, step: int, env: Any, done: torch.Tensor, alive: torch.Tensor) -> None: ...


@dataclass
class EpisodeResults:
    """Outcome of each env's first episode: ``success``, ``failed`` ``(N,) bool``, ``steps (N,) int64``."""

    success: torch.Tensor
    failed: torch.Tensor
    steps: torch.Tensor


def run_first_episodes(
    env: Any,
    policy: Callable[[Any], torch.Tensor],
    *,
    tiles: torch.Tensor,
    rule: EpisodeRule,
    max_steps: int,
    distance: float = SUCCESS_DISTANCE,
    observers: Sequence[StepObserver] = (),
    on_step: Callable[[int, torch.Tensor], None] | None = None,
    check_every: int = 10,
) -> EpisodeResults:
    """Run one episode in every env (held on ``tiles (N,)`` with the env's evaluation commands).

    The env is put in evaluation mode (which resets every env; seed before calling) and left in it.
    ``policy(obs) -> actions (N, 12)`` runs under inference mode. An env's episode is its first one: after
    ``rule`` ends it the env keeps running (auto-reset) but is ignored. Stops when every episode has ended
    or after ``max_steps``; episodes still running then end unsuccessful. ``on_step(step, alive)`` is a
    progress hook; the all-ended check syncs with the host every ``check_every`` steps only.
    """
    d = env.device
    n = env.num_envs
    env.set_eval_mode(True, tiles=tiles.to(d), distance=distance)
    obs = env.get_observations()
    alive = torch.ones(n, dtype=torch.bool, device=d)
    success = torch.zeros(n, dtype=torch.bool, device=d)
    failed = torch.zeros(n, dtype=torch.bool, device=d)
    steps = torch.full((n,), max_steps, dtype=torch.long, device=d)
    with torch.inference_mode():
        for t in range(max_steps):  # policy steps; all envs advance together
            for o in observers:
                o.before_step(t, obs, env, alive)
            obs, _, done, _ = env.step(policy(obs))
            ended, ok = rule.update(t, env, done)
            ended = ended & alive
            success |= ended & ok
            failed |= ended & env.failed_buf
            steps = torch.where(ended, torch.full_like(steps, t + 1), steps)
            for o in observers:
                o.after_step(t, env, done, alive)
            alive = alive & ~ended
            if on_step is not None:
                on_step(t, alive)
            if (t + 1) % check_every == 0 and not bool(alive.any()):
                break
    return EpisodeResults(success=success, failed=failed, steps=steps)


class AttentionRecorder:
    """Per-episode GT steppable-surface ratio and FT attention ratio of a DELTA actor (observer).

    Args:
        actor: ``TerrainModel`` with ``encode_with_info(flat_obs)`` (DELTA info: ``sampling_locations``,
            ``attention``).
        num_envs: N; rows, cols, length_x, length_y: the map grid [m].
        window_steps: observations before a touchdown that are averaged (10 = 100 ms at 100 Hz).
        start_x: ``(N,)`` world x [m] from which a step counts (base over the stone field).
        obs_group: the actor's observation group.
    """

    def __init__(
        self,
        *,
        actor: Any,
        num_envs: int,
        rows: int,
        cols: int,
        length_x: float,
        length_y: float,
        window_steps: int,
        start_x: torch.Tensor,
        obs_group: str = "policy",
    ) -> None:
        if window_steps < 1:
            raise ValueError(f"window_steps must be >= 1, got {window_steps}")
        d = start_x.device
        self.actor, self.obs_group = actor, obs_group
        self.rows, self.cols, self.length_x, self.length_y = rows, cols, length_x, length_y
        self.window = int(window_steps)
        self.start_x = start_x
        self.grids = torch.zeros(self.window, num_envs, rows, cols, device=d)
        self.poses = torch.zeros(self.window, num_envs, 3, device=d)  # base x, y [m], yaw [rad]
        self.gt_sum = torch.zeros(num_envs, device=d)
        self.gt_n = torch.zeros(num_envs, device=d)
        self.ft_sum = torch.zeros(num_envs, device=d)
        self.ft_n = torch.zeros(num_envs, device=d)
        self.num_points = 0
        self._counted = torch.zeros(num_envs, dtype=torch.bool, device=d)

    def before_step(self, step: int, obs: Any, env: Any, alive: torch.Tensor) -> None:
        from deltaloco.maps import yaw_from_quat

        _, info = self.actor.encode_with_info(obs[self.obs_group])
        loc, att = info["sampling_locations"][:, -1], info["attention"][:, -1]
        self.num_points = att.shape[1] * att.shape[2]
        base_xy, yaw = env.base_pos_w[:, :2].clone(), yaw_from_quat(env.base_quat_w)
        self._counted = alive & (base_xy[:, 0] >= self.start_x)
        gt = gt_steppable_ratio(loc, base_xy, yaw, env.terrain.steppable_at)
        self.gt_sum += torch.where(self._counted, gt, torch.zeros_like(gt))
        self.gt_n += self._counted.float()
        slot = step % self.window
        self.grids[slot] = splat_bilinear(
            loc.reshape(loc.shape[0], -1, 2),
            head_averaged_attention(att),
            rows=self.rows,
            cols=self.cols,
            length_x=self.length_x,
            length_y=self.length_y,
        )
        self.poses[slot] = torch.cat([base_xy, yaw[:, None]], dim=-1)

    def after_step(self, step: int, env: Any, done: torch.Tensor, alive: torch.Tensor) -> None:
        if step + 1 < self.window:  # fewer than window observations precede these touchdowns
            return
        w, n = self.window, self.grids.shape[1]
        td = env.touchdown & self._counted[:, None]  # (N, 4) feet that touched down during this step
        p = env.touchdown_pos_w[..., :2].unsqueeze(0).expand(w, n, -1, 2).reshape(w * n, -1, 2)
        pose = self.poses.reshape(w * n, 3)
        q = world_to_map(p, pose[:, :2], pose[:, 2])
        vals = read_bilinear(
            self.grids.reshape(w * n, self.rows, self.cols), q, length_x=self.length_x, length_y=self.length_y
        )
        ratio = vals.reshape(w, n, -1).mean(dim=0) * self.num_points  # (N, 4)
        self.ft_sum += torch.where(td, ratio, torch.zeros_like(ratio)).sum(dim=-1)
        self.ft_n += td.float().sum(dim=-1)

    def per_episode(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(gt_ratio (N,), ft_ratio (N,))`` per episode; NaN where an episode counted no step/touchdown."""
        nan = torch.full_like(self.gt_sum, math.nan)
        gt = torch.where(self.gt_n > 0, self.gt_sum / self.gt_n.clamp_min(1), nan)
        ft = torch.where(self.ft_n > 0, self.ft_sum / self.ft_n.clamp_min(1), nan)
        return gt, ft


class Progress:
    """Progress lines ``[evaluate] <text> | ETA h:mm:ss``; ``done`` counts policy steps of ``total_steps``."""

    def __init__(self, total_steps: int, *, print_every: int = 100, printer: Callable[[str], None] = print):
        self.total = max(int(total_steps), 1)
        self.done = 0
        self.print_every = int(print_every)
        self.start = time.time()
        self.printer = printer

    def eta(self) -> str:
        if self.done == 0:
            return "?"
        left = (time.time() - self.start) / self.done * max(self.total - self.done, 0)
        return time.strftime("%H:%M:%S", time.gmtime(left))

    def skip(self, steps: int) -> None:
        """Work planned but not needed (a batch ended early)."""
        self.total = max(self.total - max(int(steps), 0), self.done, 1)

    def line(self, text: str) -> None:
        self.printer(f"[evaluate] {text} | ETA {self.eta()}")


def episode_stats(values: torch.Tensor) -> tuple[float, float]:
    """Mean and sample std (ddof 1) over the finite entries of ``values (E,)``; NaN where undefined."""
    v = values[torch.isfinite(values)].double()
    if v.numel() == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(unbiased=True)) if v.numel() > 1 else math.nan


class StageRule:
    """Stage-10 protocol: the episode ends with the env's episode (failure or the 4.0 s time-out) and
    succeeds with no failure and ``forward_travel >= distance`` [m]."""

    def __init__(self, *, distance: float) -> None:
        self.distance = float(distance)

    def update(self, step: int, env: Any, done: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return done, ~env.failed_buf & (env.last_forward_travel >= self.distance)


class CourseRule:
    """Course protocol: success = base x reaches ``finish_x`` without failure within ``limit_steps``;
    progress = the furthest base x reached, as a fraction of ``finish_x - spawn_x``, in [0, 1].

    Args: ``finish_x, spawn_x (N,)`` [m] world; ``limit_steps (N,) int64`` policy steps.
    """

    def __init__(self, *, finish_x: torch.Tensor, spawn_x: torch.Tensor, limit_steps: torch.Tensor) -> None:
        if bool((finish_x <= spawn_x).any()):
            raise ValueError("every course needs finish_x > spawn_x")
        self.finish_x, self.spawn_x, self.limit = finish_x, spawn_x, limit_steps
        self.max_x = spawn_x.clone()
        self._ended = torch.zeros_like(spawn_x, dtype=torch.bool)

    def update(self, step: int, env: Any, done: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = env.base_pos_w[:, 0]
        live = ~done & ~self._ended  # after a done the base is already back at the spawn point
        self.max_x = torch.where(live, torch.maximum(self.max_x, x), self.max_x)
        crossed = live & (x >= self.finish_x)
        ended = done | crossed | (step + 1 >= self.limit)
        self._ended |= ended
        return ended, crossed

    def progress(self) -> torch.Tensor:
        """``(N,)`` fraction of the course completed, in [0, 1]."""
        return ((self.max_x - self.spawn_x) / (self.finish_x - self.spawn_x)).clamp(0.0, 1.0)
