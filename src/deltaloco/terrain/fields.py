"""Evaluation fields: one stage's tiles of some terrain types, each wide enough for the evaluation commands.

A *field* is one tile of the training geometry (``grid.tile_length`` x ``grid.tile_width``, generated and
flattened at its end exactly as :func:`deltaloco.terrain.grid.grid_tile` makes it for the training grid)
with its own mirror image of ``flank`` metres on either side in y. The mirror continues the tile's surface
without a seam, so a robot that turns at the evaluation yaw rate walks on that tile's terrain the whole
episode; leaving the field ends the episode as a failure (the ``left_field`` termination reads
``tiles.field_lo/field_hi``). Which tiles: per (type, stage) a list of ``(layout seed, column)`` pairs, the
tile of ``tile_rng(layout seed, type, stage, column)``; held-out seeds (``HELDOUT_SEED_OFFSET + e``) give
layouts no training grid holds, the run's own seed its training tiles.

Fields sit in a grid, one row per (type, stage) along y and one field per layout along x
(``tile_index(type, stage, j)`` is the field of the ``j``-th pair), with a flat border around them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from deltaloco.terrain.catalog import HELDOUT_SEED_OFFSET, load_generators, pick
from deltaloco.terrain.grid import end_pad_length, grid_tile, spawn_range, tiles_terrain
from deltaloco.terrain.terrain_map import TerrainMap, assemble
from deltaloco.terrain.tile import MAX_STAGE, TileSpec


def mirror_flanks(a: np.ndarray, cells: int) -> np.ndarray:
    """``(ny + 2 cells, nx)``: ``a (ny, nx)`` between the mirror images of its first and last ``cells`` rows."""
    if not 0 <= cells <= a.shape[0]:
        raise ValueError(f"flank of {cells} rows must be within the tile's {a.shape[0]} rows")
    return np.concatenate([a[:cells][::-1], a, a[a.shape[0] - cells :][::-1]], axis=0)


def build_eval_fields(
    cfg: Mapping[str, Any],
    *,
    layouts: Mapping[tuple[str, int], Sequence[tuple[int, int]]],
    flank: float,
    spawn: Mapping[str, Any] | None = None,
) -> TerrainMap:
    """One row of fields per (type, stage), one field per layout.

    Args:
        cfg: the run's terrain config (``resolution``, ``pit_depth``, ``generators``, ``grid``: the tile
            geometry, ``end_pad_length``, ``border``).
        layouts: ``(type, stage) -> [(layout seed, column), ...]``, the same number of layouts for each;
            any type of ``cfg.generators`` (trained or not), stages 1..10. Field ``j`` of a row is
            ``tile_index(type, stage, j)``.
        flank: mirrored strip on either side of the tile [m], at most ``grid.tile_width``.
        spawn: spawn offset ranges ``{x, y_fraction, yaw}`` (as ``grid.spawn``); None: the pad's centre.

    Raises:
        ValueError: an unknown type (listing the valid ones), a stage outside 1..10, no or unequal
            numbers of layouts, or a flank wider than the tile.
    """
    generators = load_generators(cfg["generators"])
    keys = [(str(t), int(st)) for t, st in layouts]
    counts = {len(v) for v in layouts.values()}
    if not keys or counts == {0} or len(counts) != 1:
        raise ValueError(
            f"evaluation fields need the same number (>= 1) of layouts for every item, got {counts}"
        )
    for name, stage in keys:
        pick(generators, name, what="terrain type of an evaluation field")
        if not 1 <= stage <= MAX_STAGE:
            raise ValueError(f"stage must be in 1..{MAX_STAGE}, got {stage} for {name}")
    grid = cfg["grid"]
    spec = TileSpec.from_terrain_config(cfg)
    end_pad = end_pad_length(grid, spec)
    if not 0 <= float(flank) <= spec.width:
        raise ValueError(f"flank must be in [0, grid.tile_width = {spec.width:g}] m, got {flank}")
    cells = int(round(float(flank) / spec.resolution))
    width = spec.width + 2 * cells * spec.resolution
    spawn_r = spawn_range(spawn, spec, key="evaluation spawn")
    types = tuple(dict.fromkeys(name for name, _ in keys))

    rows, meta = [], []
    for r, ((name, stage), fields) in enumerate(zip(keys, layouts.values())):  # a few rows x a few fields
        row = []
        for j, (seed, column) in enumerate(fields):
            h, s, tile = grid_tile(
                generators, name, stage, seed=int(seed), column=int(column), spec=spec, end_pad_length=end_pad
            )
            row.append((mirror_flanks(h, cells), mirror_flanks(s, cells)))
            meta.append((types.index(name), stage, r, j, tile.spawn_xy, tile.spawn_yaw, tile.elements))
        rows.append(row)
    heights, steppable, origin = assemble(rows, resolution=spec.resolution, border=float(grid["border"]))

    n = len(meta)
    origin_xy = np.array([[m[3] * spec.length, m[2] * width] for m in meta], dtype=np.float64)
    offset = np.array([0.0, cells * spec.resolution])  # the tile inside its field
    size_xy = np.tile([spec.length, width], (n, 1))
    return tiles_terrain(
        heights,
        steppable,
        origin,
        resolution=spec.resolution,
        length=spec.length,
        type_names=types,
        meta=[(m[0], m[1], m[3], m[5], m[6]) for m in meta],
        origin_xy=origin_xy,
        size_xy=size_xy,
        spawn_xy=origin_xy + offset + np.array([m[4] for m in meta], dtype=np.float64),
        # the flat strip behind the pad (the previous field's run-out, or the border) belongs to the field
        field_lo=origin_xy - [end_pad, 0.0],
        field_hi=origin_xy + size_xy,
        spawn_range=np.tile(spawn_r, (n, 1)),
    )


def seed_independent(cfg: Mapping[str, Any], items: Sequence[tuple[str, int]]) -> list[tuple[str, int]]:
    """The ``(type, stage)`` items whose generator makes the same tile for every seed (it draws nothing,
    e.g. stairs without ``start_jitter``, as configs made before it): for them a held-out layout is the
    training tile."""
    generators = load_generators(cfg["generators"])
    spec = TileSpec.from_terrain_config(cfg)
    end_pad = end_pad_length(cfg["grid"], spec)
    out = []
    for name, stage in items:  # a few items, two tiles each
        a, b = (
            grid_tile(generators, name, int(stage), seed=s, column=0, spec=spec, end_pad_length=end_pad)
            for s in (0, HELDOUT_SEED_OFFSET)
        )
        if np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]):
            out.append((str(name), int(stage)))
    return out
