"""Evaluation-only terrain elements of the mixed courses (never placed in the training grid).

- :func:`terraced_holes`: terraced platforms rising in steps, perforated by irregular elliptical holes
  (course 3).
- :func:`curved_gaps`: elevated platforms separated by gaps whose edges curve across the strip
  (course 4; the course reaches the elevated level with a stair flight before it).

Same signature and conventions as the training generators; holes and gaps drop the stage-10 pit depth
(``spec.pit_depth_at(MAX_STAGE)``) below the local surface at every stage (evaluation-only elements have no
curriculum) and are not steppable.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from deltaloco.terrain.discrete import gap_layout
from deltaloco.terrain.tile import MAX_STAGE, Tile, TileSpec, at_stage, make_tile

Param = float | Sequence[float]


def terraced_holes(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    terrace_height: Param,
    terrace_length: Param,
    hole_semi_major: Sequence[float],
    hole_aspect: Sequence[float],
    hole_density: Param,
    irregularity: Param,
    margin: float,
) -> Tile:
    """Terraces rising by ``terrace_height`` every ``terrace_length`` with irregular elliptical holes.

    Args:
        terrace_height: rise from one terrace to the next [m].
        terrace_length: length of each terrace along x [m].
        hole_semi_major: ``[min, max]`` semi-major axis of the holes [m].
        hole_aspect: ``[min, max]`` ratio semi-minor / semi-major.
        hole_density: holes per square metre of terrace.
        irregularity: relative amplitude of the boundary wobble (0: exact ellipses).
        margin: holes keep their centres this far from the pad and the tile ends [m].
    """
    rise = at_stage(terrace_height, stage, name="terrace_height")
    tread = at_stage(terrace_length, stage, name="terrace_length")
    density = at_stage(hole_density, stage, name="hole_density")
    wobble = at_stage(irregularity, stage, name="irregularity")
    if tread <= 2 * spec.resolution or density < 0 or not 0 <= wobble < 0.5:
        raise ValueError(
            f"terraced_holes need terrace_length > 2 cells, hole_density >= 0, irregularity in [0, 0.5); "
            f"got {tread}, {density}, {wobble}"
        )
    x, y = spec.coords()
    start = spec.pad_length
    terrace = np.where(x >= start, np.floor((x - start) / tread + 1e-9) + 1, 0.0)
    level = np.broadcast_to((rise * terrace)[None, :], spec.shape)

    x_lo, x_hi = start + margin, spec.length - margin
    n = int(rng.poisson(density * max(x_hi - x_lo, 0.0) * spec.width))
    cx = rng.uniform(x_lo, x_hi, n)
    cy = rng.uniform(0.0, spec.width, n)
    a = rng.uniform(*hole_semi_major, n)
    b = a * rng.uniform(*hole_aspect, n)
    theta = rng.uniform(0, np.pi, n)
    harmonics = np.array([2, 3, 5])
    amp = wobble * rng.uniform(0, 1, (n, 3)) / len(harmonics)
    phase = rng.uniform(0, 2 * np.pi, (n, 3))

    dx = x[None, None, :] - cx[:, None, None]
    dy = y[None, :, None] - cy[:, None, None]
    c, s = np.cos(theta)[:, None, None], np.sin(theta)[:, None, None]
    u = (c * dx + s * dy) / a[:, None, None]
    v = (-s * dx + c * dy) / b[:, None, None]
    phi = np.arctan2(v, u)[..., None]
    boundary = 1 + (amp[:, None, None, :] * np.cos(harmonics * phi + phase[:, None, None, :])).sum(-1)
    hole = (u * u + v * v < boundary * boundary).any(0) if n else np.zeros(spec.shape, bool)
    h = np.where(hole, level - spec.pit_depth_at(MAX_STAGE), level)
    return make_tile(
        spec,
        h,
        ~hole,
        end_height=float(rise * terrace[-1]),
        elements=("terraced_platforms", "elliptical_holes"),
    )


def curved_gaps(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    gap_width: Param,
    platform_min: Param,
    platform_max: Param,
    curve_amplitude: Param,
    curve_wavelength: Param,
) -> Tile:
    """Platforms separated by gaps whose centre line is a sine across the strip, ``x = x_k + A sin(2 pi y / lambda + phi_k)``.

    Args:
        gap_width: gap width along x [m].
        platform_min / platform_max: platform length between gaps (at the curve's mean line) [m].
        curve_amplitude: ``A``, how far the gap bends forward/back [m].
        curve_wavelength: ``lambda``, the bend's period across y [m].
    """
    w = at_stage(gap_width, stage, name="gap_width")
    amp = at_stage(curve_amplitude, stage, name="curve_amplitude")
    lam = at_stage(curve_wavelength, stage, name="curve_wavelength")
    p_min = at_stage(platform_min, stage, name="platform_min")
    if w <= 0 or lam <= 0 or p_min <= 2 * amp:
        raise ValueError(
            f"curved_gaps need gap_width > 0, curve_wavelength > 0 and platform_min > 2 * curve_amplitude "
            f"(so gaps never cross); got {w}, {lam}, {p_min} vs {amp}"
        )
    starts, _ = gap_layout(
        rng, spec.pad_length + amp, spec.length, w, p_min, at_stage(platform_max, stage, name="platform_max")
    )
    phase = rng.uniform(0, 2 * np.pi, starts.shape[0])
    x, y = spec.coords()
    # gap k's leading edge at each row: (G, ny)
    edge = starts[:, None] + amp * np.sin(2 * np.pi * y[None, :] / lam + phase[:, None])
    d = x[None, None, :] - edge[:, :, None]
    in_gap = ((d >= 0) & (d < w)).any(0)
    h = np.where(in_gap, -spec.pit_depth_at(MAX_STAGE), 0.0)
    return make_tile(spec, h, ~in_gap, end_height=0.0, elements=("elevated_platforms", "curved_gaps"))
