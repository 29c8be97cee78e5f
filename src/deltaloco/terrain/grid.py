"""The training layout: ``grid.columns`` independently seeded tiles per (terrain type, stage), merged into
one heightfield, with the rectangle of terrain of its stage around each tile (its *field*) and the range of
its spawn pose.

Arrangement (``grid.arrangement``):

- ``stage_columns`` (the default): one column of tiles per stage along x; along y the rows are the
  terrain types, each type's ``columns`` tiles side by side. A robot that drifts sideways off its tile
  walks onto another tile of its stage (another layout of its type, or at the edge of a type's block the
  next type), never onto a neighbouring stage; its field is the whole stage column (y) and its tile's
  length (x), and leaving the field ends the episode as a failure where ``env.terminations`` has
  ``left_field``.
- ``stage_rows`` (runs made before the option; their stored config has no ``arrangement``): one row of
  tiles per stage along y, the types' tiles side by side along x; the field is the stage row.

Walking along +x a robot stays on its own tile for the whole 4 s episode (tiles are longer than the spawn
point plus 1.2 m/s x 4 s). The last ``grid.end_pad_length`` metres of every tile are flattened at the
tile's end level: that strip lies right behind the next tile's spawn pad, so a robot that steps back from
its spawn point finds flat ground there, not the previous tile's pits; the field includes it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from deltaloco.terrain.catalog import HELDOUT_SEED_OFFSET, Generator, load_generators, pick, tile_rng
from deltaloco.terrain.terrain_map import (
    Segment,
    TerrainMap,
    TileTable,
    assemble,
    build_lookup,
    nearest_height,
)
from deltaloco.terrain.tile import EVAL_ONLY_ELEMENTS, MAX_STAGE, Tile, TileSpec

ARRANGEMENTS = ("stage_columns", "stage_rows")


def grid_tile(
    generators: Mapping[str, Generator],
    name: str,
    stage: int,
    *,
    seed: int,
    column: int,
    spec: TileSpec,
    end_pad_length: float,
) -> tuple[np.ndarray, np.ndarray, Tile]:
    """The ``(seed, name, stage, column)`` tile as the grid holds it: generated, checked, and its last
    ``end_pad_length`` metres flattened at its end level. Returns ``heights``, ``steppable`` (writable copies)
    and the generated :class:`Tile`.

    Raises:
        ValueError: the generator made an evaluation-only element or returned the wrong shape.
    """
    tile = generators[name](stage, tile_rng(seed, name, stage, column), spec=spec)
    if EVAL_ONLY_ELEMENTS.intersection(tile.elements):
        raise ValueError(
            f"terrain type {name!r} makes evaluation-only elements {sorted(tile.elements)}; "
            f"those belong in courses only (evaluation-only: {sorted(EVAL_ONLY_ELEMENTS)})"
        )
    if tile.heights.shape != spec.shape:
        raise ValueError(f"generator {name!r} returned shape {tile.heights.shape}, expected {spec.shape}")
    run_out = spec.coords()[0] >= spec.length - end_pad_length  # (nx,) columns flattened at the end
    heights, steppable = tile.heights.copy(), tile.steppable.copy()
    heights[:, run_out] = tile.end_height
    steppable[:, run_out] = True
    return heights, steppable, tile


def end_pad_length(grid: Mapping[str, Any], spec: TileSpec) -> float:
    """``grid.end_pad_length`` [m] (0 when absent, as in runs made before it), validated against ``spec``."""
    end_pad = float(grid.get("end_pad_length", 0.0))
    if not 0 <= end_pad <= spec.length - spec.pad_length - 4 * spec.resolution:
        raise ValueError(
            f"grid.end_pad_length must be in [0, tile_length - pad_length - 4 cells] "
            f"= [0, {spec.length - spec.pad_length - 4 * spec.resolution:g}] m, got {end_pad}"
        )
    return end_pad


def spawn_range(spawn: Mapping[str, Any] | None, spec: TileSpec, *, key: str = "grid.spawn") -> np.ndarray:
    """``(3,)`` half-ranges ``(dx [m], dy [m], dyaw [rad])`` of the uniform spawn offsets from a config node
    ``{x: [m], y_fraction: of the tile's half-width, yaw: [rad]}`` (absent: zeros, every robot at the pad's
    centre facing +x, as in runs made before the option). The spawn point stays on the flat pad."""
    if spawn is None:
        return np.zeros(3)
    unknown = sorted(set(spawn) - {"x", "y_fraction", "yaw"})
    if unknown:
        raise ValueError(f"{key}: unknown key(s) {unknown}; valid: ['x', 'y_fraction', 'yaw']")
    dx, frac, dyaw = (float(spawn.get(k, 0.0)) for k in ("x", "y_fraction", "yaw"))
    if not 0.0 <= dx <= 0.5 * spec.pad_length:
        raise ValueError(f"{key}.x must be in [0, pad_length / 2 = {0.5 * spec.pad_length:g}] m, got {dx}")
    if not 0.0 <= frac <= 1.0:
        raise ValueError(f"{key}.y_fraction must be in [0, 1], got {frac}")
    if not 0.0 <= dyaw <= math.pi:
        raise ValueError(f"{key}.yaw must be in [0, pi] rad, got {dyaw}")
    return np.array([dx, frac * 0.5 * spec.width, dyaw])


def build_training_grid(cfg: Mapping[str, Any], *, seed: int) -> TerrainMap:
    """Generate every (stage, type, column) tile and merge them.

    Args:
        cfg: the terrain config (``cfg.terrain`` of the composed config): ``resolution``, ``pit_depth``,
            ``generators`` and ``grid`` (``stages``, ``tile_length``, ``tile_width``, ``pad_length``,
            ``border``, ``columns``: tiles per (type, stage), 0 to leave a type out; ``end_pad_length``:
            flat run-out at the end of each tile [m], 0 when absent; ``arrangement``: ``stage_columns`` or
            ``stage_rows``, the latter when absent; ``spawn``: spawn offset ranges, none when absent).
        seed: same seed -> bit-identical arrays; must be below ``HELDOUT_SEED_OFFSET`` (those seeds are the
            held-out evaluation layouts').

    Raises:
        ValueError: a column names an unknown type (the message lists the valid ones), a stage is out of
            1..10, a generator produced an evaluation-only element, or the seed is a held-out one.
    """
    if not 0 <= int(seed) < HELDOUT_SEED_OFFSET:
        raise ValueError(
            f"seed must be in [0, {HELDOUT_SEED_OFFSET}) for the training grid, got {seed} "
            f"(seeds from {HELDOUT_SEED_OFFSET} on are the held-out evaluation layouts)"
        )
    grid = cfg["grid"]
    generators = load_generators(cfg["generators"])
    columns = {str(k): int(v) for k, v in grid["columns"].items()}
    for name, count in columns.items():
        pick(generators, name, what="terrain type in grid.columns")
        if count < 0:
            raise ValueError(f"grid.columns.{name} must be >= 0, got {count}")
    type_names = tuple(n for n, c in columns.items() if c > 0)
    if not type_names:
        raise ValueError(f"grid.columns selects no terrain; set a count > 0 for some of {sorted(generators)}")
    stages = [int(s) for s in grid["stages"]]
    if not stages or any(not 1 <= s <= MAX_STAGE for s in stages):
        raise ValueError(f"grid.stages must be a non-empty list of stages in 1..{MAX_STAGE}, got {stages}")
    arrangement = str(grid.get("arrangement", "stage_rows"))
    if arrangement not in ARRANGEMENTS:
        raise ValueError(f"grid.arrangement={arrangement!r}; valid: {', '.join(ARRANGEMENTS)}")
    spec = TileSpec.from_terrain_config(cfg)
    end_pad = end_pad_length(grid, spec)
    spawn = spawn_range(grid.get("spawn"), spec)
    lanes = [(t, name, c) for t, name in enumerate(type_names) for c in range(columns[name])]

    blocks: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    meta = []
    for i, stage in enumerate(stages):  # tile generation happens once per run; T is a few hundred
        for j, (t, name, c) in enumerate(lanes):
            heights_t, steppable_t, tile = grid_tile(
                generators, name, stage, seed=seed, column=c, spec=spec, end_pad_length=end_pad
            )
            # (row along y, column along x) of the tile in the merged field
            pos = (j, i) if arrangement == "stage_columns" else (i, j)
            blocks[pos] = (heights_t, steppable_t)
            meta.append((t, stage, c, pos, tile.spawn_xy, tile.spawn_yaw, tile.elements))
    n_rows = 1 + max(p[0] for p in blocks)
    n_cols = 1 + max(p[1] for p in blocks)
    heights, steppable, origin = assemble(
        [[blocks[(r, k)] for k in range(n_cols)] for r in range(n_rows)],
        resolution=spec.resolution,
        border=float(grid["border"]),
    )

    size = np.array([spec.length, spec.width])
    origin_xy = np.array([[m[3][1], m[3][0]] for m in meta], dtype=np.float64) * size
    spawn_xy = origin_xy + np.array([m[4] for m in meta], dtype=np.float64)
    # the field: the rectangle of terrain of the tile's stage around it (plus the flat run-out behind it)
    if arrangement == "stage_columns":
        field_lo = origin_xy * [1.0, 0.0] - [end_pad, 0.0]
        field_hi = np.stack([origin_xy[:, 0] + spec.length, np.full(len(meta), n_rows * spec.width)], -1)
    else:
        field_lo = origin_xy * [0.0, 1.0] - [end_pad, 0.0]
        field_hi = np.stack([np.full(len(meta), n_cols * spec.length), origin_xy[:, 1] + spec.width], -1)
    return tiles_terrain(
        heights,
        steppable,
        origin,
        resolution=spec.resolution,
        length=spec.length,
        type_names=type_names,
        meta=[(m[0], m[1], m[2], m[5], m[6]) for m in meta],
        origin_xy=origin_xy,
        size_xy=np.tile(size, (len(meta), 1)),
        spawn_xy=spawn_xy,
        field_lo=field_lo,
        field_hi=field_hi,
        spawn_range=np.tile(spawn, (len(meta), 1)),
    )


def tiles_terrain(
    heights: np.ndarray,
    steppable: np.ndarray,
    origin: tuple[float, float],
    *,
    resolution: float,
    length: float,
    type_names: tuple[str, ...],
    meta: list[tuple[int, int, int, float, tuple[str, ...]]],
    origin_xy: np.ndarray,
    size_xy: np.ndarray,
    spawn_xy: np.ndarray,
    field_lo: np.ndarray,
    field_hi: np.ndarray,
    spawn_range: np.ndarray,
) -> TerrainMap:
    """The :class:`TerrainMap` of a layout of generated tiles (the training grid, evaluation fields): per
    tile ``meta`` = ``(type index, stage, column, spawn yaw, elements)`` and the ``(T, 2)`` / ``(T, 3)``
    arrays; no finish lines or time limits, one segment per tile of ``length`` [m], the (type, stage,
    column) lookup, arrays made read-only."""
    type_index = np.array([m[0] for m in meta], dtype=np.int64)
    stage = np.array([m[1] for m in meta], dtype=np.int64)
    column = np.array([m[2] for m in meta], dtype=np.int64)
    nan = np.full(len(meta), np.nan)
    tiles = TileTable(
        origin_xy=np.asarray(origin_xy, dtype=np.float64),
        size_xy=np.asarray(size_xy, dtype=np.float64),
        type_index=type_index,
        stage=stage,
        column=column,
        spawn_xy=np.asarray(spawn_xy, dtype=np.float64),
        spawn_yaw=np.array([m[3] for m in meta], dtype=np.float64),
        spawn_z=nearest_height(heights, origin, resolution, spawn_xy),
        finish_x=nan,
        time_limit=nan.copy(),
        field_lo=np.asarray(field_lo, dtype=np.float64),
        field_hi=np.asarray(field_hi, dtype=np.float64),
        spawn_range=np.asarray(spawn_range, dtype=np.float64),
    )
    segments = tuple(
        Segment(
            tile=i,
            x_start=float(origin_xy[i, 0]),
            x_end=float(origin_xy[i, 0] + length),
            type_name=type_names[m[0]],
            stage=m[1],
            elements=m[4],
        )
        for i, m in enumerate(meta)
    )
    heights.flags.writeable = False
    steppable.flags.writeable = False
    return TerrainMap(
        heights=heights,
        steppable=steppable,
        resolution=resolution,
        origin=origin,
        tiles=tiles,
        type_names=type_names,
        segments=segments,
        tile_lookup=build_lookup(type_index, stage, column, len(type_names)),
    )
