"""The four mixed evaluation courses: long strips chaining training generators and evaluation-only elements.

Each course is a flat start pad, its segments (each built by a generator at a given stage, raised to the
level where the previous one ended so joins are continuous), and a flat finish pad. Courses are stacked
along y into one :class:`TerrainMap` whose tiles are the courses (type ``course_k``, stage 0), with the
finish line and the time limit ``(finish_x - spawn_x) / speed * time_factor`` per course.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from deltaloco.terrain.catalog import load_generators, pick, tile_rng, with_params
from deltaloco.terrain.terrain_map import (
    Segment,
    TerrainMap,
    TileTable,
    assemble,
    build_lookup,
    nearest_height,
)
from deltaloco.terrain.tile import TileSpec, at_stage

_SEGMENT_KEYS = {"type", "stage", "length", "params"}


def build_courses(cfg: Mapping[str, Any], *, seed: int | Sequence[int]) -> TerrainMap:
    """Build every course of ``cfg.courses.layout``.

    Args:
        cfg: the terrain config: ``resolution``, ``pit_depth``, ``generators``, ``eval_generators`` and
            ``courses`` (``width``, ``start_length``, ``end_length``, ``segment_pad``, ``speed``,
            ``time_factor``, ``border``, ``layout``: course name -> list of segments ``{type, stage,
            length, params}``).
        seed: same seed -> bit-identical arrays. Several seeds: one copy of every course per seed (its
            own layout), the copy of ``seed[j]`` in tile column ``j`` (``tile_index(course, 0, j)``).

    Raises:
        ValueError: a segment names an unknown type (the message lists the valid ones) or has unknown keys.
    """
    cc = cfg["courses"]
    train = load_generators(cfg["generators"])
    extra = load_generators(cfg["eval_generators"], what="eval_generators")
    clash = sorted(set(train) & set(extra))
    if clash:
        raise ValueError(f"eval_generators reuse training type names {clash}; give them distinct names")
    generators = {**train, **extra}
    res = float(cfg["resolution"])
    width = float(cc["width"])
    start_len, end_len = float(cc["start_length"]), float(cc["end_length"])
    ny = int(round(width / res))

    seeds = [int(seed)] if isinstance(seed, int | np.integer) else [int(s) for s in seed]
    if not seeds:
        raise ValueError("build_courses needs at least one seed")
    strips, meta, segs = [], [], []
    layout = [(j, s, course, segs_) for j, s in enumerate(seeds) for course, segs_ in cc["layout"].items()]
    for k, (j, layout_seed, course, segments) in enumerate(layout):  # 4 courses per seed, a few segments
        level, x = 0.0, start_len
        parts = [np.zeros((ny, int(round(start_len / res))), np.float32)]
        masks = [np.ones_like(parts[0], bool)]
        for s_i, seg in enumerate(segments):
            unknown = sorted(set(seg) - _SEGMENT_KEYS)
            if unknown:
                raise ValueError(
                    f"courses.layout.{course}[{s_i}]: unknown keys {unknown}; valid: {sorted(_SEGMENT_KEYS)}"
                )
            name, stage = str(seg["type"]), int(seg["stage"])
            at_stage(0.0, stage)  # validates the stage
            gen = with_params(
                pick(generators, name, what=f"terrain type in courses.layout.{course}"),
                seg.get("params") or {},
                label=f"courses.layout.{course}[{s_i}]",
            )
            spec = TileSpec(
                length=float(seg["length"]),
                width=width,
                resolution=res,
                pad_length=float(cc["segment_pad"]),
                pit_depth=cfg["pit_depth"],  # validated and normalised by __post_init__
            )
            tile = gen(stage, tile_rng(layout_seed, f"{course}/{name}", s_i), spec=spec)
            parts.append(tile.heights + np.float32(level))
            masks.append(tile.steppable)
            length = tile.heights.shape[1] * res
            segs.append((k, x, x + length, name, stage, tile.elements))
            level += tile.end_height
            x += length
        parts.append(np.full((ny, int(round(end_len / res))), level, np.float32))
        masks.append(np.ones_like(parts[-1], bool))
        strips.append((np.concatenate(parts, 1), np.concatenate(masks, 1), level))
        meta.append((course, x, x + end_len, j))

    nx = max(s[0].shape[1] for s in strips)
    # shorter courses continue flat at their final level up to the longest one
    blocks = [
        [
            (
                np.pad(h, ((0, 0), (0, nx - h.shape[1])), mode="edge"),
                np.pad(m, ((0, 0), (0, nx - m.shape[1])), mode="edge"),
            )
        ]
        for h, m, _ in strips
    ]
    heights, steppable, origin = assemble(blocks, resolution=res, border=float(cc["border"]))
    n = len(meta)
    origin_xy = np.stack([np.zeros(n), np.arange(n) * width], -1)
    spawn_xy = origin_xy + np.array([0.5 * start_len, 0.5 * width])
    finish_x = np.array([m[1] for m in meta], dtype=np.float64)
    speed, factor = float(cc["speed"]), float(cc["time_factor"])
    if speed <= 0 or factor <= 0:
        raise ValueError(f"courses.speed and courses.time_factor must be > 0, got {speed}, {factor}")
    names = tuple(dict.fromkeys(m[0] for m in meta))
    size_xy = np.stack([[m[2] for m in meta], np.full(n, width)], -1).astype(np.float64)
    tiles = TileTable(
        origin_xy=origin_xy,
        size_xy=size_xy,
        type_index=np.array([names.index(m[0]) for m in meta], dtype=np.int64),
        stage=np.zeros(n, dtype=np.int64),
        column=np.array([m[3] for m in meta], dtype=np.int64),
        spawn_xy=spawn_xy,
        spawn_yaw=np.zeros(n),
        spawn_z=nearest_height(heights, origin, res, spawn_xy),
        finish_x=finish_x,
        time_limit=(finish_x - spawn_xy[:, 0]) / speed * factor,
        field_lo=origin_xy.copy(),  # the course's own strip: leaving it sideways ends the episode
        field_hi=origin_xy + size_xy,
        spawn_range=np.zeros((n, 3)),
    )
    heights.flags.writeable = False
    steppable.flags.writeable = False
    return TerrainMap(
        heights=heights,
        steppable=steppable,
        resolution=res,
        origin=origin,
        tiles=tiles,
        type_names=names,
        segments=tuple(
            Segment(tile=k, x_start=a, x_end=b, type_name=t, stage=s, elements=e) for k, a, b, t, s, e in segs
        ),
        tile_lookup=build_lookup(tiles.type_index, tiles.stage, tiles.column, len(names)),
    )
