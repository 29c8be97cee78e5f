"""The paper's figures from a run: DELTA's attention on stepping stones and the terrain gallery (PNG).

``python -m deltaloco.evaluate figures run=<run> [only=[attention,gallery]] [out=results/figures]``
(``conf/evaluate_figures.yaml``).

- ``attention_<run>-<it>.png``: at one stepping-stone state, (a) the clean elevation map (z in the base
  frame, height colormap) with the final-layer sampling locations and the touchdowns of the next
  ``touchdown_steps`` steps, (b) the head-averaged attention splatted bilinearly over the map grid
  (black = 0, blue to red = increasing weight) with the same points.
- ``terrain_gallery.png``: every training terrain type at stages 1/5/10 and the four mixed courses.
  ``deltaloco.terrain.preview.render`` draws one whole figure per file, so the gallery draws its panels
  with the same conventions (``terrain`` colormap, non-steppable cells black) on shared axes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from deltaloco.evaluation.attention import head_averaged_attention, splat_bilinear, world_to_map
from deltaloco.evaluation.protocol import CheckpointRef, run_first_episodes, seed_everything
from deltaloco.obs_layout import SUCCESS_DISTANCE
from deltaloco.plotting import pyplot, save
from deltaloco.terrain.preview import draw_heights

FIGURES = ("attention", "gallery")
"""The figures :func:`make_figures` draws (``only=``)."""


def attention_colormap():  # noqa: ANN201
    """Black at zero weight, then blue to red for increasing attention."""
    from matplotlib.colors import LinearSegmentedColormap

    return LinearSegmentedColormap.from_list("delta_attention", ["black", "#1f3cff", "#b000b0", "#ff2a00"])


class _Snapshot:
    """Observer of env 0: encoder info at ``step`` and the touchdowns of the following ``horizon`` steps."""

    def __init__(self, actor: Any, step: int, horizon: int) -> None:
        self.actor, self.step, self.horizon = actor, int(step), int(horizon)
        self.state: dict[str, Any] | None = None
        self.touchdowns: list[torch.Tensor] = []

    def before_step(self, step: int, obs: Any, env: Any, alive: torch.Tensor) -> None:
        if step != self.step or not bool(alive[0]):
            return
        from deltaloco.maps import yaw_from_quat

        _, info = self.actor.encode_with_info(obs["policy"][:1])
        _, clean_map = self.actor.split(obs["critic"][:1])
        self.state = {
            "map": clean_map[0].cpu(),
            "locations": info["sampling_locations"][:1, -1],
            "attention": info["attention"][:1, -1],
            "base_xy": env.base_pos_w[:1, :2].clone(),
            "yaw": yaw_from_quat(env.base_quat_w[:1]),
        }

    def after_step(self, step: int, env: Any, done: torch.Tensor, alive: torch.Tensor) -> None:
        if self.state is not None and step < self.step + self.horizon and bool(alive[0]):
            self.touchdowns.append(env.touchdown_pos_w[0, env.touchdown[0], :2].clone())


def capture_attention_state(
    ctx: Any, *, item: str, stage: int, step: int, touchdown_steps: int, seed: int
) -> dict[str, Any]:
    """Run one stepping-stone episode of the checkpoint and capture the encoder state at ``step``.

    ``ctx`` is an :class:`deltaloco.evaluation.suites.EvalContext`. Returns the clean map ``(H, W, 3)``,
    final-layer ``locations (P, 2)`` [m], head-averaged ``weights (P,)``, the attention grid ``(H, W)`` and
    the next touchdowns ``(Q, 2)`` [m, map frame of that state] (numpy).
    """
    from deltaloco.evaluation.protocol import StageRule

    ctx.grid_items[(item, stage)] = None
    ctx.env_sizes.setdefault("grid", 1)
    env = ctx.grid_env()
    actor = ctx.actor(env)
    with torch.inference_mode():
        _, info = actor.encode_with_info(env.get_observations()["policy"])
    if "sampling_locations" not in info:
        raise ValueError(
            f"the attention figure needs a DELTA encoder; this run has {type(actor.encoder).__name__}"
        )
    tile = env.terrain_map.tile_index(item, stage)
    snap = _Snapshot(actor, step, touchdown_steps)
    seed_everything(seed)
    run_first_episodes(
        env,
        actor,
        tiles=torch.full((env.num_envs,), tile, dtype=torch.long),
        rule=StageRule(distance=SUCCESS_DISTANCE),
        max_steps=min(step + touchdown_steps + 1, int(env.max_episode_length)),
        observers=[snap],
    )
    if snap.state is None:
        raise ValueError(f"the episode ended before step {step}; choose a smaller figures.attention.step")
    s = snap.state
    m = ctx.cfg.map
    weights = head_averaged_attention(s["attention"])
    grid = splat_bilinear(
        s["locations"].reshape(1, -1, 2),
        weights,
        rows=int(m.rows),
        cols=int(m.cols),
        length_x=float(m.length_x),
        length_y=float(m.length_y),
    )
    td = torch.cat(snap.touchdowns) if snap.touchdowns else torch.zeros(0, 2, device=s["base_xy"].device)
    td_map = world_to_map(td[None], s["base_xy"], s["yaw"])[0] if td.numel() else td
    return {
        "map": s["map"].numpy(),
        "locations": s["locations"].reshape(-1, 2).cpu().numpy(),
        "weights": weights[0].cpu().numpy(),
        "grid": grid[0].cpu().numpy(),
        "touchdowns": td_map.cpu().numpy(),
    }


def draw_attention(
    path: Path, state: dict[str, Any], *, length_x: float, length_y: float, title: str, dpi: int = 140
) -> Path:
    """Save the two-panel attention figure of a :func:`capture_attention_state` result."""
    plt = pyplot()
    rows, cols = state["grid"].shape
    dx, dy = length_x / (rows - 1), length_y / (cols - 1)
    extent = (-length_x / 2 - dx / 2, length_x / 2 + dx / 2, -length_y / 2 - dy / 2, length_y / 2 + dy / 2)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4))
    z = np.clip(state["map"][..., 2], -0.8, 0.8)  # the encoders' clamp (deltaloco.models.map_norm)
    im0 = axes[0].imshow(z.T, origin="lower", extent=extent, cmap="terrain", interpolation="nearest")
    fig.colorbar(im0, ax=axes[0], fraction=0.03, label="z, base frame [m]")
    g = state["grid"]
    im1 = axes[1].imshow(
        g.T,
        origin="lower",
        extent=extent,
        cmap=attention_colormap(),
        vmin=0.0,
        vmax=max(float(g.max()), 1e-6),
    )
    fig.colorbar(im1, ax=axes[1], fraction=0.03, label="head-averaged attention (bilinear splat)")
    loc, td = state["locations"], state["touchdowns"]
    for ax, sub in zip(axes, ("(a) elevation map and final-layer samples", "(b) attention")):
        ax.scatter(loc[:, 0], loc[:, 1], s=10, c="white", edgecolors="black", linewidths=0.4, label="samples")
        if len(td):
            ax.scatter(td[:, 0], td[:, 1], s=40, marker="x", c="yellow", label="next touchdowns")
        ax.plot([0], [0], marker=">", c="red", ms=8)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_xlabel("x, base forward [m]")
        ax.set_ylabel("y, base left [m]")
        ax.set_title(sub, fontsize=9)
    axes[0].legend(loc="lower left", fontsize=7, framealpha=0.6)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    return save(fig, path, dpi=dpi)


def _draw_height(
    ax: Any, heights: np.ndarray, steppable: np.ndarray, extent: tuple, clip_below: float
) -> Any:
    im = draw_heights(ax, heights, steppable, extent, clip_below=clip_below)
    ax.set_xticks([])
    ax.set_yticks([])
    return im


def terrain_gallery(
    cfg: DictConfig,
    path: Path,
    *,
    stages: Sequence[int] = (1, 5, 10),
    types: Sequence[str] | None = None,
    dpi: int = 110,
) -> Path:
    """Every training type of ``cfg.terrain`` (``grid.columns`` > 0, or ``types``) at ``stages`` (a grid of
    panels, one column per type) above the four mixed courses (one full-width row each)."""
    from deltaloco.terrain import build_courses, load_generators, tile_rng
    from deltaloco.terrain.tile import TileSpec

    t = cfg.terrain
    gens = load_generators(t.generators)
    names = list(types) if types is not None else [str(k) for k, v in t.grid.columns.items() if int(v) > 0]
    bad = [n for n in names if n not in gens]
    if bad:
        raise ValueError(f"unknown terrain types {bad}; valid: {sorted(gens)}")
    spec = TileSpec.from_terrain_config(t)
    courses = build_courses(t, seed=int(cfg.seed))
    plt = pyplot()
    n_c = len(courses.type_names)
    fig = plt.figure(figsize=(2.4 * len(names), 1.9 * len(stages) + 2.2 * n_c))
    spec_grid = fig.add_gridspec(
        len(stages) + n_c, len(names), height_ratios=[1.9] * len(stages) + [2.2] * n_c
    )
    for j, name in enumerate(names):  # 8 types x 3 stages of small numpy tiles
        for i, stage in enumerate(stages):
            tile = gens[name](int(stage), tile_rng(int(cfg.seed), name, int(stage), 0), spec=spec)
            ax = fig.add_subplot(spec_grid[i, j])
            ny, nx = tile.heights.shape
            _draw_height(
                ax, tile.heights, tile.steppable, (0, nx * spec.resolution, 0, ny * spec.resolution), -0.3
            )
            ax.set_title(f"{name}, stage {stage}", fontsize=8)
    res = courses.resolution
    ny = int(round(float(courses.tiles.size_xy[0, 1]) / res))
    b = int(round(-courses.origin[1] / res))
    for k, name in enumerate(courses.type_names):
        rows = slice(b + k * ny, b + (k + 1) * ny)
        h, s = courses.heights[rows], courses.steppable[rows]
        ax = fig.add_subplot(spec_grid[len(stages) + k, :])
        extent = (courses.origin[0], courses.origin[0] + h.shape[1] * res, 0.0, ny * res)
        _draw_height(ax, h, s, extent, -0.3 + float(h[s].min()))
        ax.axvline(float(courses.tiles.finish_x[k]), color="red", lw=1)
        ax.set_title(f"{name} (finish at x = {courses.tiles.finish_x[k]:.1f} m, red)", fontsize=8)
    fig.suptitle(
        "training terrains (columns: type, rows: stage) and mixed evaluation courses; black: not steppable"
    )
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    return save(fig, path, dpi=dpi)


def make_figures(
    target: str | Path | None,
    *,
    only: Sequence[str] = FIGURES,
    out: str | Path | None = None,
    device: str | None = None,
    iteration: int | None = None,
    run_overrides: Sequence[str] = (),
    eval_overrides: Sequence[str] = (),
) -> list[Path]:
    """The figures of ``only`` for a run (the gallery alone needs no run: it uses the default config)."""
    from deltaloco.config import compose, load_eval_config, resolve_device
    from deltaloco.evaluation.protocol import resolve_checkpoint
    from deltaloco.evaluation.suites import EvalContext
    from deltaloco.provenance import device_name, git_commit
    from deltaloco.rundir import load_run_config

    ecfg = load_eval_config(eval_overrides)
    out_dir = Path(out if out is not None else ecfg.figures.out)
    ref: CheckpointRef | None = None
    if target is not None:
        ref = resolve_checkpoint(target, iteration=iteration)
        cfg = load_run_config(ref.run_dir, run_overrides)
    elif "attention" in only:
        raise ValueError("the attention figure needs a run directory or checkpoint")
    else:
        cfg = compose(list(run_overrides))
    written = []
    if "gallery" in only:
        written.append(
            terrain_gallery(cfg, out_dir / "terrain_gallery.png", stages=list(ecfg.figures.gallery.stages))
        )
    if "attention" in only and ref is not None:
        a = ecfg.figures.attention
        dev = resolve_device(str(device or ecfg.device))
        ctx = EvalContext(cfg=cfg, checkpoint=ref, device=dev, seeds=[int(a.seed)], episodes=1, max_envs=1)
        state = capture_attention_state(
            ctx,
            item=str(a.item),
            stage=int(a.stage),
            step=int(a.step),
            touchdown_steps=int(a.touchdown_steps),
            seed=int(a.seed),
        )
        m = cfg.map
        title = (
            f"{ref.run_dir.name}: {a.item} stage {a.stage}, step {a.step} | checkpoint {ref.iteration} | "
            f"commit {git_commit()[:10]} | {device_name(dev)}"
        )
        path = out_dir / f"attention_{ref.run_dir.name}-{ref.iteration}.png"
        written.append(
            draw_attention(path, state, length_x=float(m.length_x), length_y=float(m.length_y), title=title)
        )
    return written
