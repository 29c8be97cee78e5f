"""Generators of the three discrete training terrains: gaps, stepping stones, grid stones.

Signature ``f(stage, rng, *, spec, **params) -> Tile`` as in :mod:`deltaloco.terrain.continuous`. Everything
that is not a platform or stone top lies ``spec.pit_depth_at(stage)`` below the local surface and is marked not
steppable, so a foot that misses sinks and the episode fails. The fine-grained stepping stones are
:func:`stepping_stones` with half the stone radius (a second config entry, no second generator).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from deltaloco.terrain.tile import Tile, TileSpec, at_stage, make_tile

Param = float | Sequence[float]


def gap_layout(
    rng: np.random.Generator, start: float, end: float, gap: float, platform_min: float, platform_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """Gap start positions along x: the first at ``start``, then platforms of random length in between.

    Returns ``gap_starts (G,)`` [m] and ``platform_lengths (G,)`` [m] (the platform after each gap).
    """
    if not 0 < platform_min <= platform_max:
        raise ValueError(f"need 0 < platform_min <= platform_max, got {platform_min}, {platform_max}")
    count = int(np.ceil((end - start) / (gap + platform_min))) + 1
    plats = rng.uniform(platform_min, platform_max, size=count)
    starts = start + np.concatenate([[0.0], np.cumsum(gap + plats[:-1])])
    return starts, plats


def gaps(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    gap_width: Param,
    platform_min: Param,
    platform_max: Param,
    height_variation: Param,
) -> Tile:
    """Platforms separated by straight trenches across the tile (the first gap at the end of the pad).

    Args:
        gap_width: trench width along x [m].
        platform_min / platform_max: platform length along x is uniform in this range [m].
        height_variation: each platform's level is offset by a uniform value in ``[-v, v]`` [m].
    """
    w = at_stage(gap_width, stage, name="gap_width")
    var = at_stage(height_variation, stage, name="height_variation")
    if w <= 0:
        raise ValueError(f"gap_width must be > 0, got {w}")
    starts, _ = gap_layout(
        rng,
        spec.pad_length,
        spec.length,
        w,
        at_stage(platform_min, stage, name="platform_min"),
        at_stage(platform_max, stage, name="platform_max"),
    )
    levels = rng.uniform(-var, var, size=starts.shape[0])
    x, _ = spec.coords()
    k = np.searchsorted(starts, x, side="right") - 1
    in_gap = (k >= 0) & (x - starts[np.maximum(k, 0)] < w)
    level = np.where(k >= 0, levels[np.maximum(k, 0)], 0.0)
    profile = np.where(in_gap, level - spec.pit_depth_at(stage), level)
    shape = spec.shape
    return make_tile(
        spec,
        np.broadcast_to(profile[None, :], shape),
        np.broadcast_to(~in_gap[None, :], shape),
        end_height=0.0,
        elements=("gaps",),
    )


def stepping_stones(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    stone_radius: Param,
    stone_gap: Param,
    jitter: Param,
    radius_variation: Param,
    height_variation: Param,
    grade: float,
) -> Tile:
    """Round stones (vertical cylinders) on a jittered square lattice over a deep pit.

    Args:
        stone_radius: largest stone radius [m].
        stone_gap: nominal edge-to-edge distance between neighbouring stones [m] (lattice pitch is
            ``2 * radius + gap``).
        jitter: each centre moves by up to ``jitter * gap / 2`` along x and y (0: regular, 1: stones may
            touch); it never lets stones overlap.
        radius_variation: each radius is uniform in ``[(1 - v) * radius, radius]`` (fraction).
        height_variation: each stone top is offset by a uniform value in ``[-v, v]`` [m].
        grade: mean rise of the stone tops per metre along x (negative: descending stones) [m/m].
    """
    r = at_stage(stone_radius, stage, name="stone_radius")
    g = at_stage(stone_gap, stage, name="stone_gap")
    jit = at_stage(jitter, stage, name="jitter")
    rvar = at_stage(radius_variation, stage, name="radius_variation")
    hvar = at_stage(height_variation, stage, name="height_variation")
    if r <= spec.resolution or g < 0 or not 0 <= jit <= 1 or not 0 <= rvar < 1:
        raise ValueError(
            f"stepping_stones need stone_radius > one cell ({spec.resolution} m), stone_gap >= 0, "
            f"jitter in [0, 1], radius_variation in [0, 1); got {r}, {g}, {jit}, {rvar}"
        )
    pitch = 2 * r + g
    x0 = spec.pad_length + g + r  # first column of stones: one gap clear of the pad
    n_cols = int(np.ceil((spec.length - x0) / pitch)) + 2
    n_rows = int(np.ceil(spec.width / pitch)) + 2
    y0 = 0.5 * spec.width - (n_rows // 2) * pitch  # lattice centred across the tile
    cx = x0 + np.arange(n_cols)[None, :] * pitch + rng.uniform(-1, 1, (n_rows, n_cols)) * jit * g / 2
    cy = y0 + np.arange(n_rows)[:, None] * pitch + rng.uniform(-1, 1, (n_rows, n_cols)) * jit * g / 2
    radius = r * (1 - rvar * rng.uniform(0, 1, (n_rows, n_cols)))
    top = grade * (cx - spec.pad_length) + rng.uniform(-hvar, hvar, (n_rows, n_cols))

    x, y = spec.coords()
    X, Y = np.meshgrid(x, y)
    # the stone containing a point sits at the nearest lattice node or one of its 8 neighbours
    jx = np.rint((X - x0) / pitch).astype(int)[..., None] + np.array([-1, 0, 1, -1, 0, 1, -1, 0, 1])
    jy = np.rint((Y - y0) / pitch).astype(int)[..., None] + np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1])
    valid = (jx >= 0) & (jx < n_cols) & (jy >= 0) & (jy < n_rows)
    jx, jy = np.clip(jx, 0, n_cols - 1), np.clip(jy, 0, n_rows - 1)
    inside = valid & (
        (X[..., None] - cx[jy, jx]) ** 2 + (Y[..., None] - cy[jy, jx]) ** 2 <= radius[jy, jx] ** 2
    )
    on_stone = inside.any(-1)
    stone_top = np.take_along_axis(top[jy, jx], inside.argmax(-1)[..., None], -1)[..., 0]
    ground = grade * np.maximum(X - spec.pad_length, 0.0) - spec.pit_depth_at(stage)
    h = np.where(on_stone, stone_top, ground)
    return make_tile(
        spec,
        h,
        on_stone,
        end_height=float(grade * (spec.length - spec.pad_length)),
        elements=("stepping_stones",),
    )


def grid_stones(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    stone_size: Param,
    stone_gap: Param,
    height_variation: Param,
    alternate_height: Param,
) -> Tile:
    """Square stones on a regular, axis-aligned grid over a deep pit.

    Args:
        stone_size: side of each square stone [m].
        stone_gap: edge-to-edge distance between stones, in x and y [m].
        height_variation: each stone top is offset by a uniform value in ``[-v, v]`` [m].
        alternate_height: extra height of every other stone in a checkerboard pattern [m] (0 in
            training; the "alternating grid stones" of evaluation course 2 raise it).
    """
    a = at_stage(stone_size, stage, name="stone_size")
    g = at_stage(stone_gap, stage, name="stone_gap")
    hvar = at_stage(height_variation, stage, name="height_variation")
    alt = at_stage(alternate_height, stage, name="alternate_height")
    if a <= 2 * spec.resolution or g < 0:
        raise ValueError(f"grid_stones need stone_size > 2 cells and stone_gap >= 0, got {a}, {g}")
    pitch = a + g
    x_first = spec.pad_length + g
    n_rows = int(np.ceil(spec.width / pitch)) + 2
    y_first = 0.5 * (spec.width - a) - (n_rows // 2) * pitch  # a stone centred on the spawn line
    x, y = spec.coords()
    ix = np.floor((x - x_first) / pitch).astype(int)
    iy = np.floor((y - y_first) / pitch).astype(int)
    in_x = (ix >= 0) & ((x - x_first) - ix * pitch < a)
    in_y = (y - y_first) - iy * pitch < a
    ix = np.maximum(ix, 0)
    levels = rng.uniform(-hvar, hvar, size=(iy.max() + 1, ix.max() + 1))
    checker = ((iy[:, None] + ix[None, :]) % 2) * alt
    on_stone = in_y[:, None] & in_x[None, :]
    h = np.where(on_stone, levels[iy[:, None], ix[None, :]] + checker, -spec.pit_depth_at(stage))
    return make_tile(spec, h, on_stone, end_height=0.0, elements=("grid_stones",))
