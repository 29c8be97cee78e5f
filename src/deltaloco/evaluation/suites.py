"""Evaluation suites: stage-10 training terrains, fine stepping stones, mixed courses, attention analysis.

Each suite is chosen by ``_target_`` in ``conf/evaluate/default.yaml`` and returns rows of the evals CSV
(docs/tables.md): one per (item, eval seed). The three grid suites share one env on *evaluation fields*
(:func:`deltaloco.terrain.fields.build_eval_fields`): for every (type, stage) they need, one field per
layout of every eval seed, each a tile of the run's training geometry between its own mirror images, wide
enough for the evaluation commands; leaving a field is a failure (``left_field``). ``layouts="heldout"``
(the default) generates eval seed ``e``'s layouts from the seed ``HELDOUT_SEED_OFFSET + e``, which no
training grid uses; ``"training"`` takes the run's own training tiles (same geometry, for measuring what
the held-out layouts change). Courses run on ``deltaloco.terrain.build_courses`` (one copy per layout seed)
with the episode length raised to the longest time limit and the course commands.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from deltaloco.evaluation.protocol import (
    AttentionRecorder,
    CheckpointRef,
    CourseRule,
    EpisodeResults,
    Progress,
    StageRule,
    episode_layout,
    episode_stats,
    load_actor,
    run_first_episodes,
    seed_everything,
)
from deltaloco.obs_layout import SUCCESS_DISTANCE

LAYOUT_MODES = ("heldout", "training")
"""``layouts`` of an evaluation: held-out layouts per eval seed, or the run's own training tiles."""

NAN = float("nan")


class EvalContext:
    """What every suite shares: the run config, checkpoint, device, seeds, counts, layouts, envs, actor.

    Args:
        cfg: the run's config (``config.yaml``, plus any evaluation overrides).
        checkpoint: the evaluated checkpoint.
        device: torch device.
        seeds: evaluation seeds; episodes: episodes per (item, seed).
        max_envs: cap on parallel envs (larger counts run in several batches).
        print_every: progress line every this many policy steps; printer: where lines go.
        layouts: ``heldout`` or ``training`` (module docstring).
        layouts_per_seed: fields per (type, stage) and eval seed; a seed's episodes are dealt over them.
        flank_fraction: mirrored strip on either side of each field's tile, of the tile's width, in [0, 1].
        margin: how far [m] the base may leave its field before the episode fails (``left_field``).
        spawn: spawn offset ranges on the fields ``{x, y_fraction, yaw}`` (as ``terrain.grid.spawn``).
    """

    def __init__(
        self,
        *,
        cfg: DictConfig,
        checkpoint: CheckpointRef,
        device: str,
        seeds: Sequence[int],
        episodes: int,
        max_envs: int,
        print_every: int = 100,
        printer: Callable[[str], None] = print,
        layouts: str = "heldout",
        layouts_per_seed: int = 1,
        flank_fraction: float = 0.75,
        margin: float = 0.0,
        spawn: Mapping[str, float] | None = None,
    ) -> None:
        if not seeds or episodes < 1 or max_envs < 1:
            raise ValueError(
                f"need >= 1 seed, episodes >= 1, max_envs >= 1; got {list(seeds)}, {episodes}, {max_envs}"
            )
        if len(set(seeds)) != len(seeds) or any(int(s) < 0 for s in seeds):
            raise ValueError(f"seeds must be distinct integers >= 0, got {list(seeds)}")
        if layouts not in LAYOUT_MODES:
            raise ValueError(f"layouts={layouts!r}; valid: {', '.join(LAYOUT_MODES)}")
        if int(layouts_per_seed) < 1:
            raise ValueError(f"layouts_per_seed must be >= 1, got {layouts_per_seed}")
        if not 0.0 <= float(flank_fraction) <= 1.0:
            raise ValueError(f"field.flank_fraction must be in [0, 1], got {flank_fraction}")
        self.cfg, self.checkpoint, self.device = cfg, checkpoint, device
        self.seeds, self.episodes, self.max_envs = [int(s) for s in seeds], int(episodes), int(max_envs)
        self.print_every, self.printer = int(print_every), printer
        self.layouts, self.layouts_per_seed = layouts, int(layouts_per_seed)
        self.flank = float(flank_fraction) * float(cfg.terrain.grid.tile_width)  # [m]
        self.margin = float(margin)
        self.spawn = dict(spawn) if spawn is not None else None
        self.grid_items: dict[tuple[str, int], None] = {}  # (type, stage) of the fields, in order
        self.env_sizes: dict[str, int] = {}
        self.notes: list[str] = []
        self._envs: dict[str, Any] = {}
        self._actor: Any = None

    def env(self, key: str, build: Callable[[int], Any]) -> Any:
        """The env of ``key`` (built once with ``env_sizes[key]`` envs by ``build(num_envs)``)."""
        if key not in self._envs:
            self._envs[key] = build(self.env_sizes[key])
        return self._envs[key]

    def actor(self, env: Any) -> Any:
        """The checkpoint's deterministic actor (built with the first env asked for)."""
        if self._actor is None:
            self._actor = load_actor(self.cfg, self.checkpoint.path, env, self.device)
        return self._actor

    def layout_seed(self, seed: int) -> int:
        """The terrain seed of eval seed ``seed``'s layouts: held-out, or the run's own."""
        from deltaloco.terrain.catalog import HELDOUT_SEED_OFFSET

        return HELDOUT_SEED_OFFSET + int(seed) if self.layouts == "heldout" else int(self.cfg.seed)

    def field_layouts(self, item: str) -> list[tuple[int, int]]:
        """``(layout seed, column)`` of ``item``'s fields: ``layouts_per_seed`` per eval seed, in seed order
        (eval seed ``ctx.seeds[i]`` has fields ``i * L .. i * L + L - 1``). ``training``: the run's tiles of
        ``item`` in turn (its ``grid.columns``; column 0 for a type it did not train on)."""
        count = max(1, int(self.cfg.terrain.grid.columns.get(item, 0)))
        return [
            (self.layout_seed(s), k if self.layouts == "heldout" else k % count)
            for s in self.seeds
            for k in range(self.layouts_per_seed)
        ]

    def eval_cfg(self, env: Mapping[str, Any] | None = None) -> DictConfig:
        """The run's config for an evaluation env: the ``left_field`` failure added (runs made before it
        have none) with this evaluation's margin, plus ``env`` overrides."""
        term = {"_target_": "deltaloco.envs.terminations.left_field", "params": {"margin": self.margin}}
        extra = {"terminations": {"left_field": term}, **dict(env or {})}
        return OmegaConf.merge(self.cfg, {"env": extra})  # type: ignore[return-value]

    def grid_env(self) -> Any:
        from deltaloco.envs import make_env
        from deltaloco.terrain.fields import build_eval_fields, seed_independent

        def build(n: int) -> Any:
            layouts = {key: self.field_layouts(key[0]) for key in self.grid_items}
            terrain = build_eval_fields(self.cfg.terrain, layouts=layouts, flank=self.flank, spawn=self.spawn)
            if self.layouts == "heldout":
                for name, stage in seed_independent(self.cfg.terrain, list(self.grid_items)):
                    self.notes.append(
                        f"{name} stage {stage}: the held-out layouts equal the run's training tile (this "
                        f"run's config generates {name} the same for every seed)"
                    )
                    self.printer(f"[evaluate] note: {self.notes[-1]}")
            return make_env(self.eval_cfg(), self.device, num_envs=n, terrain=terrain)

        return self.env("grid", build)

    def trained_types(self) -> list[str]:
        """The run's training terrain types (``terrain.grid.columns`` > 0), in grid order."""
        return [str(k) for k, v in self.cfg.terrain.grid.columns.items() if int(v) > 0]


def _row(suite: str, item: str, seed: int, episodes: int, ctx: EvalContext, **values: float) -> dict:
    row = {
        "suite": suite,
        "item": item,
        "eval_seed": seed,
        "episodes": episodes,
        "success_rate": NAN,
        "layouts": ctx.layouts,
        "layout_seed": ctx.layout_seed(seed),
        "checkpoint_iteration": ctx.checkpoint.iteration,
        "mean_progress": NAN,
        "gt_steppable_ratio_mean": NAN,
        "gt_steppable_ratio_std": NAN,
        "ft_attention_ratio_mean": NAN,
        "ft_attention_ratio_std": NAN,
    }
    row.update(values)
    return row


class _Suite(abc.ABC):
    """Shared batch loop: for each seed, the episodes of :meth:`items` run in parallel batches."""

    name = ""
    env_key = "grid"

    @abc.abstractmethod
    def items(self, ctx: EvalContext) -> list[str]:
        """The names evaluated by this suite (terrain types or course names)."""

    def prepare(self, ctx: EvalContext) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Register what the shared env needs (before any env is built)."""

    def build_env(self, ctx: EvalContext) -> Any:
        return ctx.grid_env()

    def max_steps(self, env: Any, items: list[str]) -> int:
        return int(env.max_episode_length)

    @abc.abstractmethod
    def run_batch(
        self,
        ctx: EvalContext,
        env: Any,
        items: list[str],
        item_of_env: torch.Tensor,
        on_step: Callable,
        seed_index: int,
    ) -> tuple[EpisodeResults, dict]:
        """Run one batch of first episodes of eval seed ``ctx.seeds[seed_index]``; returns their results and
        suite-specific extras."""

    def run(
        self,
        ctx: EvalContext,
        *,
        skip: Collection[int] = (),
        emit: Callable[[list[dict]], None] | None = None,
    ) -> list[dict]:
        """Rows of every eval seed not in ``skip``; ``emit(rows)`` gets each seed's rows as it finishes."""
        seeds = [s for s in ctx.seeds if s not in set(skip)]
        if not seeds:
            return []
        items = self.items(ctx)
        env = self.build_env(ctx)
        layout = [i.to(env.device) for i in episode_layout(len(items), ctx.episodes, env.num_envs)]
        steps = self.max_steps(env, items)
        total = len(items) * ctx.episodes * len(seeds)
        progress = Progress(
            len(layout) * len(seeds) * steps, print_every=ctx.print_every, printer=ctx.printer
        )
        progress.line(
            f"{self.name}: {', '.join(items)} | {len(seeds)} seeds x {ctx.episodes} episodes "
            f"in batches of {env.num_envs} envs, up to {steps} steps each"
        )
        rows, finished = [], 0
        for seed in seeds:  # a handful of seeds, each a few parallel batches
            seed_index = ctx.seeds.index(seed)
            seed_everything(seed)
            outcomes: list[tuple[torch.Tensor, EpisodeResults, dict]] = []
            for b, item_of_env in enumerate(layout):
                used = item_of_env >= 0
                label = f"{self.name} seed {seed} batch {b + 1}/{len(layout)}"

                def on_step(step: int, alive: torch.Tensor, used=used, label=label, base=finished) -> None:
                    progress.done += 1
                    if (step + 1) % progress.print_every == 0:
                        ended = base + int((~alive & used).sum())
                        progress.line(f"{label}: step {step + 1}/{steps}, episodes {ended}/{total}")

                res, extra = self.run_batch(ctx, env, items, item_of_env, on_step, seed_index)
                progress.skip(steps - int(res.steps.max()))
                finished += int(used.sum())
                outcomes.append((item_of_env, res, extra))
            new = self.rows(ctx, items, seed, outcomes)
            for r in new:
                progress.line(
                    f"{self.name} seed {seed} {r['item']}: SR {r['success_rate']:.3f} ({r['episodes']} episodes), "
                    f"episodes {finished}/{total}"
                )
            rows += new
            if emit is not None:
                emit(new)
        return rows

    def _loop(
        self,
        ctx: EvalContext,
        env: Any,
        tiles: torch.Tensor,
        rule: Any,
        max_steps: int,
        on_step: Callable,
        observers: Sequence[Any] = (),
    ) -> EpisodeResults:
        return run_first_episodes(
            env,
            ctx.actor(env),
            tiles=tiles,
            rule=rule,
            max_steps=max_steps,
            distance=getattr(self, "distance", SUCCESS_DISTANCE),
            observers=observers,
            on_step=on_step,
        )

    def rows(self, ctx: EvalContext, items: list[str], seed: int, outcomes: list) -> list[dict]:
        out = []
        for k, item in enumerate(items):
            succ = torch.cat([r.success[i == k] for i, r, _ in outcomes])
            out.append(
                _row(self.name, item, seed, int(succ.numel()), ctx, success_rate=float(succ.float().mean()))
            )
        return out


class TrainingSuite(_Suite):
    """Stage-``stage`` SR on every training terrain of the run (the paper's Table I protocol).

    Args: stage: difficulty stage (10); distance: success distance [m] (3.2, ``SUCCESS_DISTANCE``).
    """

    name = "training"

    def __init__(self, *, stage: int = 10, distance: float = SUCCESS_DISTANCE) -> None:
        if not 1 <= stage <= 10 or distance <= 0:
            raise ValueError(f"stage must be in 1..10 and distance > 0 m; got {stage}, {distance}")
        self.stage, self.distance = int(stage), float(distance)

    def items(self, ctx: EvalContext) -> list[str]:
        return ctx.trained_types()

    def prepare(self, ctx: EvalContext) -> None:
        for item in self.items(ctx):
            ctx.grid_items[(item, self.stage)] = None

    def tiles(self, ctx: EvalContext, env: Any, items: list[str], item_of_env: torch.Tensor, seed_index: int):  # noqa: ANN201
        """``(N,)`` tile of each env: a ``stage`` field of its item among eval seed ``seed_index``'s layouts,
        dealt in turn along the batch (idle envs: the first item's)."""
        tm, per_seed = env.terrain_map, ctx.layouts_per_seed
        for t in items:
            tm.tile_index(t, self.stage)  # a clear error for a missing field
        type_of = torch.tensor([tm.type_names.index(t) for t in items], device=env.device)
        column = seed_index * per_seed + torch.arange(env.num_envs, device=env.device) % per_seed
        return env.tile_lookup[type_of[item_of_env.clamp(min=0)], self.stage, column]

    def run_batch(self, ctx, env, items, item_of_env, on_step, seed_index):  # noqa: ANN001, ANN201
        tiles = self.tiles(ctx, env, items, item_of_env, seed_index)
        rule = StageRule(distance=self.distance)
        return self._loop(ctx, env, tiles, rule, env.max_episode_length, on_step), {}


class FineSuite(TrainingSuite):
    """Stage-10 SR on the standard and the fine-grained stepping stones (the paper's Table II).

    Args: items: terrain types (``stepping_stones``, ``fine_stepping_stones``); stage; distance [m].
    """

    name = "fine"

    def __init__(
        self,
        *,
        items: Sequence[str] = ("stepping_stones", "fine_stepping_stones"),
        stage: int = 10,
        distance: float = SUCCESS_DISTANCE,
    ) -> None:
        super().__init__(stage=stage, distance=distance)
        if not items:
            raise ValueError("FineSuite needs at least one terrain type in items")
        self._items = [str(i) for i in items]

    def items(self, ctx: EvalContext) -> list[str]:
        valid = sorted(ctx.cfg.terrain.generators)
        bad = [i for i in self._items if i not in valid]
        if bad:
            raise ValueError(f"fine suite items {bad} are not terrain generators; valid: {valid}")
        return list(self._items)


class AttentionSuite(TrainingSuite):
    """GT steppable-surface ratio and FT attention ratio on stage-10 stepping stones (DELTA encoders only).

    Args:
        item: terrain type (``stepping_stones``); stage; distance [m].
        window_steps: policy steps before each touchdown whose attention is averaged (10 = 100 ms).
        field_start: a step counts once the base is this far [m] past the end of the tile's spawn pad
            (``terrain.grid.pad_length``), so the metrics describe the stone field, not the flat pad.
    """

    name = "attention"

    def __init__(
        self,
        *,
        item: str = "stepping_stones",
        stage: int = 10,
        distance: float = SUCCESS_DISTANCE,
        window_steps: int = 10,
        field_start: float = 1.0,
    ) -> None:
        super().__init__(stage=stage, distance=distance)
        if window_steps < 1:
            raise ValueError(f"window_steps must be >= 1, got {window_steps}")
        self.item, self.window_steps, self.field_start = str(item), int(window_steps), float(field_start)

    def items(self, ctx: EvalContext) -> list[str]:
        return [self.item]

    def run(self, ctx: EvalContext, **kwargs: Any) -> list[dict]:
        if set(ctx.seeds) <= set(kwargs.get("skip", ())):
            return []
        env = self.build_env(ctx)
        actor = ctx.actor(env)
        with torch.inference_mode():
            _, info = actor.encode_with_info(env.get_observations()["policy"])
        if "sampling_locations" not in info:
            name = type(actor.encoder).__name__
            ctx.notes.append(
                f"attention suite skipped: {name} has no sampling locations (DELTA encoders only)"
            )
            ctx.printer(f"[evaluate] {ctx.notes[-1]}")
            return []
        return super().run(ctx, **kwargs)

    def run_batch(self, ctx, env, items, item_of_env, on_step, seed_index):  # noqa: ANN001, ANN201
        tiles = self.tiles(ctx, env, items, item_of_env, seed_index)
        origin_x = torch.as_tensor(
            env.terrain_map.tiles.origin_xy[:, 0], dtype=torch.float32, device=env.device
        )
        start_x = origin_x[tiles] + float(ctx.cfg.terrain.grid.pad_length) + self.field_start
        m = ctx.cfg.map
        recorder = AttentionRecorder(
            actor=ctx.actor(env),
            num_envs=env.num_envs,
            rows=int(m.rows),
            cols=int(m.cols),
            length_x=float(m.length_x),
            length_y=float(m.length_y),
            window_steps=self.window_steps,
            start_x=start_x,
        )
        rule = StageRule(distance=self.distance)
        res = self._loop(ctx, env, tiles, rule, env.max_episode_length, on_step, [recorder])
        gt, ft = recorder.per_episode()
        return res, {"gt": gt, "ft": ft}

    def rows(self, ctx: EvalContext, items: list[str], seed: int, outcomes: list) -> list[dict]:
        succ = torch.cat([r.success[i == 0] for i, r, _ in outcomes])
        gt = torch.cat([e["gt"][i == 0] for i, _, e in outcomes])
        ft = torch.cat([e["ft"][i == 0] for i, _, e in outcomes])
        gm, gs = episode_stats(gt)
        fm, fs = episode_stats(ft)
        n_ft = int(torch.isfinite(ft).sum())
        if n_ft < succ.numel():
            ctx.notes.append(
                f"attention seed {seed}: {succ.numel() - n_ft} episodes had no counted touchdown"
            )
        return [
            _row(
                self.name,
                self.item,
                seed,
                int(succ.numel()),
                ctx,
                success_rate=float(succ.float().mean()),
                gt_steppable_ratio_mean=gm,
                gt_steppable_ratio_std=gs,
                ft_attention_ratio_mean=fm,
                ft_attention_ratio_std=fs,
            )
        ]


class CourseSuite(_Suite):
    """The four mixed courses (the paper's Table IV): SR within each course's time limit, mean progress.

    Args:
        commands: evaluation command ranges ``{lin_vel_x, lin_vel_y, ang_vel_z: [low, high]}`` [m/s, rad/s]
            (default v_x = 1.0, no turning: a yaw-rate command would steer off a 4 m wide course).
    """

    name = "courses"
    env_key = "courses"

    def __init__(self, *, commands: dict | None = None) -> None:
        self.commands = dict(
            commands or {"lin_vel_x": [1.0, 1.0], "lin_vel_y": [0.0, 0.0], "ang_vel_z": [0.0, 0.0]}
        )
        if sorted(self.commands) != ["ang_vel_z", "lin_vel_x", "lin_vel_y"]:
            raise ValueError(f"commands needs lin_vel_x, lin_vel_y, ang_vel_z; got {sorted(self.commands)}")
        self._terrain = None

    def layout_seeds(self, ctx: EvalContext) -> list[int]:
        """The distinct layout seeds of the eval seeds; course copy ``j`` is ``layout_seeds[j]``'s."""
        return list(dict.fromkeys(ctx.layout_seed(s) for s in ctx.seeds))

    def terrain(self, ctx: EvalContext) -> Any:
        from deltaloco.terrain import build_courses

        if self._terrain is None:
            self._terrain = build_courses(ctx.cfg.terrain, seed=self.layout_seeds(ctx))
        return self._terrain

    def items(self, ctx: EvalContext) -> list[str]:
        return list(self.terrain(ctx).type_names)

    def build_env(self, ctx: EvalContext) -> Any:
        from deltaloco.envs import make_env

        terrain = self.terrain(ctx)
        dt = float(ctx.cfg.env.policy_dt)
        # the env's own time-out must never end an episode before the course's time limit does
        length = (math.ceil(float(terrain.tiles.time_limit.max()) / dt) + 2) * dt
        cfg = ctx.eval_cfg({"episode_length_s": length, "eval_commands": self.commands})
        return ctx.env("courses", lambda n: make_env(cfg, ctx.device, num_envs=n, terrain=terrain))

    def max_steps(self, env: Any, items: list[str]) -> int:
        return int(math.ceil(float(env.terrain_map.tiles.time_limit.max()) / env.policy_dt))

    def run_batch(self, ctx, env, items, item_of_env, on_step, seed_index):  # noqa: ANN001, ANN201
        tt = env.terrain_map.tiles
        copy = self.layout_seeds(ctx).index(ctx.layout_seed(ctx.seeds[seed_index]))
        tile_of = torch.tensor([env.terrain_map.tile_index(c, 0, copy) for c in items], device=env.device)
        tiles = tile_of[item_of_env.clamp(min=0)]

        def col(a: Any) -> torch.Tensor:
            return torch.as_tensor(a, dtype=torch.float32, device=env.device)[tiles]

        limit = torch.ceil(col(tt.time_limit) / env.policy_dt).long()
        rule = CourseRule(finish_x=col(tt.finish_x), spawn_x=col(tt.spawn_xy[:, 0]), limit_steps=limit)
        res = self._loop(ctx, env, tiles, rule, self.max_steps(env, items), on_step)
        return res, {"progress": rule.progress()}

    def rows(self, ctx: EvalContext, items: list[str], seed: int, outcomes: list) -> list[dict]:
        out = []
        for k, item in enumerate(items):
            succ = torch.cat([r.success[i == k] for i, r, _ in outcomes])
            prog = torch.cat([e["progress"][i == k] for i, _, e in outcomes])
            out.append(
                _row(
                    self.name,
                    item,
                    seed,
                    int(succ.numel()),
                    ctx,
                    success_rate=float(succ.float().mean()),
                    mean_progress=float(prog.double().mean()),
                )
            )
        return out


def plan(ctx: EvalContext, suites: Sequence[_Suite]) -> None:
    """Register the fields the grid suites need and size the shared envs (``ctx.env_sizes``); call before
    running."""
    for s in suites:
        s.prepare(ctx)
    for s in suites:
        need = len(s.items(ctx)) * ctx.episodes
        ctx.env_sizes[s.env_key] = min(max(ctx.env_sizes.get(s.env_key, 0), need), ctx.max_envs)


def run_suites(
    ctx: EvalContext,
    suites: Sequence[_Suite],
    *,
    done: Collection[tuple[str, int]] = (),
    emit: Callable[[list[dict]], None] | None = None,
) -> list[dict]:
    """Run every suite in order and return the new rows; ``(suite, eval seed)`` parts in ``done`` are
    skipped (a resumed evaluation), and ``emit(rows)`` receives each finished part's rows."""
    plan(ctx, suites)
    rows: list[dict] = []
    for s in suites:  # four suites at most
        rows += s.run(ctx, skip=[seed for name, seed in done if name == s.name], emit=emit)
    return rows
