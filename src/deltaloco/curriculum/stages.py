"""Per-environment terrain-stage curriculum (the paper's Sec. "Policy Learning, Reward, and Curriculum").

Every env keeps one stage 1..``num_stages`` *per terrain type*: a ``(N, K)`` stage table plus ``(N, K)``
success and failure streaks. When adaptive sampling moves an env to another type, it resumes that type
at the stage (and streaks) it had reached there, so leaving a type neither loses nor inflates progress.

Rules, applied at each episode end to the env's current (type, stage) entry:

- success: no failure termination (if ``fail_on_termination``) and the base's horizontal displacement
  ``|p_end - p_start|_xy`` reaches ``success_ratio`` times the expected travel distance
  ``|(v_x, v_y)_cmd| * t_episode`` [m];
- a success increments the success streak and zeroes the failure streak, a failure the reverse;
- ``promote_after`` consecutive successes promote by one stage, ``demote_after`` consecutive failures
  demote by one (floor 1); both streaks restart after any stage change;
- stage 10 trigger = *promotion past the top stage*: an env that earns a promotion at the top stage is
  instead reset to stage 1 with probability ``top_reset_prob``, otherwise resampled uniformly from
  ``top_resample_range`` (6..10). A single lucky success at stage 10 thus does not trigger it; the same
  two-success evidence as for every other promotion does.

Then every env whose episode ended draws its next terrain type from the adaptive sampler
(:mod:`deltaloco.curriculum.sampling`). Everything is masked tensor arithmetic on the env device: no
Python loop over envs and no host synchronisation (it runs inside the env step).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch

from deltaloco.curriculum.sampling import AdaptiveTerrainSampler


class StageCurriculum:
    """Stage table ``(N, K)`` over ``N`` envs and ``K`` terrain types, plus the current type of each env.

    Args:
        num_envs: N.
        terrain_types: the K terrain type names (metrics keys), in the env's type-index order.
        device: torch device.
        name: curriculum name recorded in run configs (``standard`` / ``fine``).
        num_stages: highest stage (stages are 1..num_stages).
        initial_stage: stage of every (env, type) entry at start.
        promote_after: consecutive successes that promote.
        demote_after: consecutive failures that demote.
        top_reset_prob: probability of going back to stage 1 on promotion past the top stage.
        top_resample_range: ``[low, high]`` inclusive stage range resampled otherwise.
        success_ratio: required fraction of the expected travel distance, in (0, 1].
        fail_on_termination: count a failure-terminated episode as unsuccessful regardless of distance.
        sampler: ``functools.partial`` of :class:`AdaptiveTerrainSampler` (Hydra ``_partial_``), completed
            with ``num_types``, ``num_stages`` and ``device``; None draws types uniformly.

    Attributes (updated in place): ``stage_table (N, K) int64``, ``terrain_type (N,) int64``.
    """

    def __init__(
        self,
        *,
        num_envs: int,
        terrain_types: Sequence[str],
        device: str | torch.device = "cpu",
        name: str = "standard",
        num_stages: int = 10,
        initial_stage: int = 1,
        promote_after: int = 2,
        demote_after: int = 3,
        top_reset_prob: float = 0.2,
        top_resample_range: Sequence[int] = (6, 10),
        success_ratio: float = 0.8,
        fail_on_termination: bool = True,
        sampler: Callable[..., AdaptiveTerrainSampler] | None = None,
    ) -> None:
        names = [str(t) for t in terrain_types]
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if not names or len(set(names)) != len(names):
            raise ValueError(f"terrain_types must be non-empty and unique, got {names}")
        if not isinstance(num_stages, int) or num_stages < 2:
            raise ValueError(f"num_stages must be an int >= 2, got {num_stages!r}")
        if not 1 <= initial_stage <= num_stages:
            raise ValueError(f"initial_stage must be in 1..{num_stages}, got {initial_stage!r}")
        for key, val in (("promote_after", promote_after), ("demote_after", demote_after)):
            if not isinstance(val, int) or val < 1:
                raise ValueError(f"{key} must be an int >= 1, got {val!r}")
        if not 0.0 <= top_reset_prob <= 1.0:
            raise ValueError(f"top_reset_prob must be in [0, 1], got {top_reset_prob!r}")
        lo, hi = (int(v) for v in top_resample_range)
        if not 1 <= lo <= hi <= num_stages:
            raise ValueError(f"top_resample_range must be [low, high] with 1 <= low <= high <= {num_stages}")
        if not 0.0 < success_ratio <= 1.0:
            raise ValueError(f"success_ratio must be in (0, 1], got {success_ratio!r}")
        self.name = name
        self.terrain_types = tuple(names)
        self.num_envs = num_envs
        self.num_types = len(names)
        self.num_stages = num_stages
        self.promote_after = promote_after
        self.demote_after = demote_after
        self.top_reset_prob = float(top_reset_prob)
        self.top_resample_range = (lo, hi)
        self.success_ratio = float(success_ratio)
        self.fail_on_termination = bool(fail_on_termination)
        self.device = torch.device(device)
        shape = (num_envs, self.num_types)
        self.stage_table = torch.full(shape, int(initial_stage), dtype=torch.long, device=self.device)
        self.success_streak = torch.zeros(shape, dtype=torch.long, device=self.device)
        self.failure_streak = torch.zeros(shape, dtype=torch.long, device=self.device)
        self.sampler = None
        if sampler is not None:
            self.sampler = sampler(num_types=self.num_types, num_stages=num_stages, device=self.device)
        self.terrain_type = self._draw_types(num_envs)
        # per-type episode counters since the last metrics() call (read by the training logger)
        self._episodes = torch.zeros(self.num_types, device=self.device)
        self._successes = torch.zeros(self.num_types, device=self.device)
        # summed |displacement_xy| and expected travel [m] of those episodes (curriculum/travel_ratio)
        self._travelled = torch.zeros(self.num_types, device=self.device)
        self._expected = torch.zeros(self.num_types, device=self.device)

    @property
    def stage(self) -> torch.Tensor:
        """``(N,)`` int64 stage of every env on its current terrain type."""
        return self.stage_table.gather(1, self.terrain_type[:, None])[:, 0]

    @property
    def probs(self) -> torch.Tensor:
        """``(K,)`` current terrain-type sampling probabilities."""
        if self.sampler is None:
            return torch.full((self.num_types,), 1.0 / self.num_types, device=self.device)
        return self.sampler.probs

    def episode_success(
        self,
        *,
        command: torch.Tensor,
        episode_time: torch.Tensor,
        displacement_xy: torch.Tensor,
        failed: torch.Tensor,
    ) -> torch.Tensor:
        """``(N,)`` bool success of ending episodes.

        Args:
            command: ``(N, 3)`` (v_x [m/s], v_y [m/s], omega_z [rad/s]) held during the episode.
            episode_time: ``(N,)`` episode duration [s].
            displacement_xy: ``(N, 2)`` base position at the end minus at the start, world frame [m].
            failed: ``(N,)`` bool failure termination (fall, bad contact), False on time-out.
        """
        return self._success(*self.travel_distances(command, episode_time, displacement_xy), failed)

    @staticmethod
    def travel_distances(
        command: torch.Tensor, episode_time: torch.Tensor, displacement_xy: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(travelled, expected)``, both ``(N,)`` [m]: ``|displacement_xy|`` and ``|v_cmd_xy| * t`` (arguments
        as in :meth:`episode_success`)."""
        travelled = torch.linalg.vector_norm(displacement_xy, dim=-1)
        return travelled, torch.linalg.vector_norm(command[:, :2], dim=-1) * episode_time

    def _success(self, travelled: torch.Tensor, expected: torch.Tensor, failed: torch.Tensor) -> torch.Tensor:
        success = travelled >= self.success_ratio * expected
        if self.fail_on_termination:
            success = success & ~failed.bool()
        return success

    def update(self, done: torch.Tensor, success: torch.Tensor) -> None:
        """Apply the stage rules to envs whose episode ended, then draw their next terrain type.

        Args:
            done: ``(N,)`` bool, episode ended this step.
            success: ``(N,)`` bool, that episode succeeded (ignored where not ``done``).
        """
        done = done.bool()
        win = done & success.bool()
        lose = done & ~success.bool()
        idx = self.terrain_type[:, None]
        stage = self.stage_table.gather(1, idx)[:, 0]
        s_streak = self.success_streak.gather(1, idx)[:, 0]
        f_streak = self.failure_streak.gather(1, idx)[:, 0]
        s_streak = torch.where(win, s_streak + 1, torch.where(lose, torch.zeros_like(s_streak), s_streak))
        f_streak = torch.where(lose, f_streak + 1, torch.where(win, torch.zeros_like(f_streak), f_streak))
        promote = s_streak >= self.promote_after
        demote = f_streak >= self.demote_after
        new_stage = stage + promote.long() - demote.long()
        top = promote & (stage >= self.num_stages)
        lo, hi = self.top_resample_range
        resampled = torch.where(
            torch.rand(self.num_envs, device=self.device) < self.top_reset_prob,
            torch.ones_like(stage),
            torch.randint(lo, hi + 1, (self.num_envs,), device=self.device),
        )
        new_stage = torch.where(top, resampled, new_stage).clamp_(1, self.num_stages)
        changed = promote | demote
        s_streak = torch.where(changed, torch.zeros_like(s_streak), s_streak)
        f_streak = torch.where(changed, torch.zeros_like(f_streak), f_streak)
        self.stage_table.scatter_(1, idx, new_stage[:, None])
        self.success_streak.scatter_(1, idx, s_streak[:, None])
        self.failure_streak.scatter_(1, idx, f_streak[:, None])

        episodes = torch.zeros(self.num_types, device=self.device).index_add_(
            0, self.terrain_type, done.float()
        )
        successes = torch.zeros(self.num_types, device=self.device).index_add_(
            0, self.terrain_type, win.float()
        )
        self._episodes += episodes
        self._successes += successes
        if self.sampler is not None:
            self.sampler.update(episodes, successes, self.stage_table.float().mean(dim=0))
        # In place: the env's whole-step CUDA graph keeps the addresses of every state tensor.
        self.terrain_type.copy_(torch.where(done, self._draw_types(self.num_envs), self.terrain_type))

    def end_episodes(
        self,
        done: torch.Tensor,
        *,
        command: torch.Tensor,
        episode_time: torch.Tensor,
        displacement_xy: torch.Tensor,
        failed: torch.Tensor,
    ) -> torch.Tensor:
        """:meth:`episode_success` then :meth:`update`; returns the ``(N,)`` success mask. Also adds the
        ending episodes' travelled and expected distances [m] to their terrain type's travel-ratio sums."""
        travelled, expected = self.travel_distances(command, episode_time, displacement_xy)
        success = self._success(travelled, expected, failed)
        ended = done.float()
        # capped at the expected travel per episode: a body flung off by the solver must not swamp the sum;
        # added before update(), which draws the ending envs' next terrain type
        self._travelled.index_add_(0, self.terrain_type, torch.minimum(travelled, expected) * ended)
        self._expected.index_add_(0, self.terrain_type, expected * ended)
        self.update(done, success)
        return success

    def metrics(self) -> dict[str, torch.Tensor]:
        """0-d tensors for the training log, and reset the per-type episode counters.

        Keys: ``curriculum/stage/<type>`` (mean stage over all envs' table entries),
        ``curriculum/success_ema/<type>`` (sampler EMA; per-call rate when no sampler),
        ``curriculum/prob/<type>``, ``curriculum/episodes/<type>`` (episodes ended since the last call),
        ``curriculum/travel_ratio/<type>`` (summed base displacement, each capped at its own expected
        travel, over summed expected travel ``|v_cmd_xy| * t`` of the episodes ended since the last call,
        in [0, 1], NaN if none: how far a policy that never meets the success rule is from it),
        ``curriculum/mean_stage`` (mean over envs of their current stage).
        """
        mean_stage = self.stage_table.float().mean(dim=0)
        if self.sampler is not None:
            success = self.sampler.success_ema
        else:
            success = self._successes / self._episodes.clamp(min=1.0)
        probs = self.probs
        travel = torch.where(
            self._expected > 0, self._travelled / self._expected.clamp(min=1e-9), float("nan")
        )
        out: dict[str, torch.Tensor] = {"curriculum/mean_stage": self.stage.float().mean()}
        for k, name in enumerate(self.terrain_types):
            out[f"curriculum/stage/{name}"] = mean_stage[k]
            out[f"curriculum/success_ema/{name}"] = success[k]
            out[f"curriculum/prob/{name}"] = probs[k]
            out[f"curriculum/episodes/{name}"] = self._episodes[k].clone()
            out[f"curriculum/travel_ratio/{name}"] = travel[k]
        self._episodes.zero_()
        self._successes.zero_()
        self._travelled.zero_()
        self._expected.zero_()
        return out

    def state_dict(self) -> dict[str, object]:
        """Tensors needed to resume the curriculum exactly (stored in training checkpoints)."""
        state: dict[str, object] = {
            "terrain_types": list(self.terrain_types),
            "stage_table": self.stage_table.clone(),
            "success_streak": self.success_streak.clone(),
            "failure_streak": self.failure_streak.clone(),
            "terrain_type": self.terrain_type.clone(),
        }
        if self.sampler is not None:
            state["sampler"] = self.sampler.state_dict()
        return state

    def load_state_dict(self, state: dict[str, object]) -> None:
        if list(state["terrain_types"]) != list(self.terrain_types):
            raise ValueError(
                f"checkpoint curriculum has terrain types {state['terrain_types']}, this one {list(self.terrain_types)}"
            )
        for key in ("stage_table", "success_streak", "failure_streak", "terrain_type"):
            value = state[key].to(self.device)
            if value.shape != getattr(self, key).shape:
                raise ValueError(
                    f"{key} has shape {tuple(value.shape)}, expected {tuple(getattr(self, key).shape)}"
                )
            getattr(self, key).copy_(value)
        if self.sampler is not None and "sampler" in state:
            self.sampler.load_state_dict(state["sampler"])

    def _draw_types(self, n: int) -> torch.Tensor:
        if self.sampler is None:
            return torch.randint(0, self.num_types, (n,), device=self.device)
        return self.sampler.sample(n)
