"""The training layout: stage rows (along y) x terrain-type columns (along x), merged into one heightfield.

Stage rows run along y so that a robot drifting sideways stays on the same terrain type at a
neighbouring stage; walking along +x it stays on its own tile for the whole 4 s episode (tiles are
longer than 1 m/s x 4 s plus the spawn pad). The last ``grid.end_pad_length`` metres of every tile are
flattened at the tile's end level: that strip lies right behind the next tile's spawn pad, so a robot
that steps back from its spawn point finds flat ground there, not the previous tile's pits.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from deltaloco.terrain.catalog import load_generators, pick, tile_rng
from deltaloco.terrain.terrain_map import (
    Segment,
    TerrainMap,
    TileTable,
    assemble,
    build_lookup,
    nearest_height,
)
from deltaloco.terrain.tile import EVAL_ONLY_ELEMENTS, MAX_STAGE, TileSpec


def build_training_grid(cfg: Mapping[str, Any], *, seed: int) -> TerrainMap:
    """Generate every (stage, type, column) tile and merge them.

    Args:
        cfg: the terrain config (``cfg.terrain`` of the composed config): ``resolution``, ``pit_depth``,
            ``generators`` and ``grid`` (``stages``, ``tile_length``, ``tile_width``, ``pad_length``,
            ``border``, ``columns``: tiles per stage row for each type, 0 to leave a type out;
            ``end_pad_length``: flat run-out at the end of each tile [m], 0 when absent, as in runs made
            before it existed).
        seed: same seed -> bit-identical arrays.

    Raises:
        ValueError: a column names an unknown type (the message lists the valid ones), a stage is out of
            1..10, or a generator produced an evaluation-only element.
    """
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
    spec = TileSpec.from_terrain_config(cfg)
    end_pad = float(grid.get("end_pad_length", 0.0))
    if not 0 <= end_pad <= spec.length - spec.pad_length - 4 * spec.resolution:
        raise ValueError(
            f"grid.end_pad_length must be in [0, tile_length - pad_length - 4 cells] "
            f"= [0, {spec.length - spec.pad_length - 4 * spec.resolution:g}] m, got {end_pad}"
        )
    run_out = spec.coords()[0] >= spec.length - end_pad  # (nx,) columns flattened at the tile's end
    col_types = [(t, name, c) for t, name in enumerate(type_names) for c in range(columns[name])]

    rows, meta, segments = [], [], []
    for stage in stages:  # tile generation happens once per run; T is ~100
        row = []
        for t, name, c in col_types:
            tile = generators[name](stage, tile_rng(seed, name, stage, c), spec=spec)
            if EVAL_ONLY_ELEMENTS.intersection(tile.elements):
                raise ValueError(
                    f"terrain type {name!r} makes evaluation-only elements {sorted(tile.elements)}; "
                    f"those belong in courses only (evaluation-only: {sorted(EVAL_ONLY_ELEMENTS)})"
                )
            if tile.heights.shape != spec.shape:
                raise ValueError(
                    f"generator {name!r} returned shape {tile.heights.shape}, expected {spec.shape}"
                )
            heights_t, steppable_t = tile.heights.copy(), tile.steppable.copy()
            heights_t[:, run_out] = tile.end_height
            steppable_t[:, run_out] = True
            row.append((heights_t, steppable_t))
            meta.append((t, stage, c, tile.spawn_xy, tile.spawn_yaw, tile.elements))
        rows.append(row)
    heights, steppable, origin = assemble(rows, resolution=spec.resolution, border=float(grid["border"]))

    n_cols = len(col_types)
    idx = np.arange(len(meta))
    origin_xy = np.stack([(idx % n_cols) * spec.length, (idx // n_cols) * spec.width], -1).astype(np.float64)
    spawn_xy = origin_xy + np.array([m[3] for m in meta], dtype=np.float64)
    type_index = np.array([m[0] for m in meta], dtype=np.int64)
    stage_arr = np.array([m[1] for m in meta], dtype=np.int64)
    column = np.array([m[2] for m in meta], dtype=np.int64)
    nan = np.full(len(meta), np.nan)
    tiles = TileTable(
        origin_xy=origin_xy,
        size_xy=np.tile([spec.length, spec.width], (len(meta), 1)).astype(np.float64),
        type_index=type_index,
        stage=stage_arr,
        column=column,
        spawn_xy=spawn_xy,
        spawn_yaw=np.array([m[4] for m in meta], dtype=np.float64),
        spawn_z=nearest_height(heights, origin, spec.resolution, spawn_xy),
        finish_x=nan,
        time_limit=nan.copy(),
    )
    segments = tuple(
        Segment(
            tile=i,
            x_start=float(origin_xy[i, 0]),
            x_end=float(origin_xy[i, 0] + spec.length),
            type_name=type_names[m[0]],
            stage=m[1],
            elements=m[5],
        )
        for i, m in enumerate(meta)
    )
    heights.flags.writeable = False
    steppable.flags.writeable = False
    return TerrainMap(
        heights=heights,
        steppable=steppable,
        resolution=spec.resolution,
        origin=origin,
        tiles=tiles,
        type_names=type_names,
        segments=segments,
        tile_lookup=build_lookup(type_index, stage_arr, column, len(type_names)),
    )
