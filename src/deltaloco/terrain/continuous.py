"""Generators of the five continuous training terrains: hills, slope, stairs, steps, rough ground.

Every generator has the signature ``f(stage, rng, *, spec, **params) -> Tile``. Parameters given as
``[stage_1, stage_10]`` pairs are interpolated linearly in the stage (:func:`at_stage`); values are in SI
units (metres, radians). Continuous terrain is steppable everywhere.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from deltaloco.terrain.tile import Tile, TileSpec, at_stage, flight_profile, make_tile, smooth_noise

Param = float | Sequence[float]


def _taper(x: np.ndarray, start: float, end: float, ramp: float) -> np.ndarray:
    """``(nx,)`` weight rising 0 -> 1 over ``ramp`` after ``start`` and falling back before ``end``."""
    if ramp <= 0:
        return ((x >= start) & (x < end)).astype(np.float64)
    return np.clip(np.minimum(x - start, end - x) / ramp, 0.0, 1.0)


def _jitter(rng: np.random.Generator, jitter: float, landing_length: float, resolution: float) -> float:
    """``U(0, jitter)`` [m] rounded to whole cells (ramps and risers stay on cell boundaries); no draw at
    all for 0, so the tiles of runs made before the option are unchanged."""
    if not 0.0 <= jitter <= landing_length:
        raise ValueError(f"start_jitter must be in [0, landing_length={landing_length}] m, got {jitter}")
    if jitter <= 0:
        return 0.0
    return min(float(np.round(rng.uniform(0.0, jitter) / resolution)) * resolution, jitter)


def _scale(rng: np.random.Generator, jitter: float, name: str) -> float:
    """``U(1 - jitter, 1 + jitter)``; no draw for 0 (tiles of runs made before the option are unchanged)."""
    if not 0.0 <= jitter < 1.0:
        raise ValueError(f"{name} must be in [0, 1), got {jitter}")
    return float(rng.uniform(1.0 - jitter, 1.0 + jitter)) if jitter > 0 else 1.0


def hills(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    amplitude: Param,
    wavelength: Param,
    taper: float,
) -> Tile:
    """Smooth random hills.

    Args:
        amplitude: largest height magnitude above/below level 0 [m] (the peak-to-peak is twice this).
        wavelength: horizontal size of one hill [m].
        taper: length over which the hills fade in after the pad and out before the tile end [m], so
            neighbouring tiles and course segments meet at level 0.
    """
    amp = at_stage(amplitude, stage, name="amplitude")
    lam = at_stage(wavelength, stage, name="wavelength")
    if amp < 0:
        raise ValueError(f"hills amplitude must be >= 0, got {amp}")
    x, _ = spec.coords()
    field = smooth_noise(rng, spec.shape, spec.resolution, lam) * _taper(
        x, spec.pad_length, spec.length, taper
    )
    peak = np.abs(field).max()
    h = amp * field / peak if peak > 0 else field
    return make_tile(spec, h, np.ones(spec.shape, bool), end_height=0.0, elements=("hills",))


def rough(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    amplitude: Param,
    wavelength: float,
    taper: float,
) -> Tile:
    """Rough ground: small random bumps on level 0.

    Args:
        amplitude: largest bump height magnitude [m].
        wavelength: horizontal size of one bump [m].
        taper: fade-in/out length at the tile ends [m].
    """
    amp = at_stage(amplitude, stage, name="amplitude")
    if amp < 0:
        raise ValueError(f"rough amplitude must be >= 0, got {amp}")
    x, _ = spec.coords()
    field = smooth_noise(rng, spec.shape, spec.resolution, wavelength) * _taper(
        x, spec.pad_length, spec.length, taper
    )
    peak = np.abs(field).max()
    h = amp * field / peak if peak > 0 else field
    return make_tile(spec, h, np.ones(spec.shape, bool), end_height=0.0, elements=("rough",))


def slope(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    angle: Param,
    flights: Sequence[int],
    flight_length: float,
    landing_length: float,
    start_jitter: float = 0.0,
    grade_jitter: float = 0.0,
) -> Tile:
    """Inclined planes along x: e.g. up, a flat top, down.

    Args:
        angle: inclination of each ramp [rad].
        flights: +1 for an ascending ramp, -1 for a descending one, in walking order.
        flight_length: horizontal length of each ramp [m].
        landing_length: flat part between ramps [m].
        start_jitter: the first ramp starts ``U(0, start_jitter)`` later (whole cells) and the landing
            after it is as much shorter [m], at most ``landing_length``.
        grade_jitter: the tile's grade ``tan(angle)`` is scaled by ``U(1 - j, 1 + j)``, the same for every
            ramp (so it still ends at level 0). With both jitters 0 (runs made before them) every seed
            makes the same tile.
    """
    theta = at_stage(angle, stage, name="angle")
    if not 0 <= theta < 1.2:
        raise ValueError(f"slope angle must be in [0, 1.2) rad, got {theta}")
    x, _ = spec.coords()
    grade = np.tan(theta) * _scale(rng, grade_jitter, "grade_jitter")
    profile, _ = flight_profile(
        x,
        spec.pad_length,
        flights,
        flight_length,
        landing_length,
        lambda s: grade * s,
        first_offset=_jitter(rng, start_jitter, landing_length, spec.resolution),
    )
    h = np.broadcast_to(profile[None, :], spec.shape)
    return make_tile(spec, h, np.ones(spec.shape, bool), end_height=float(profile[-1]), elements=("slope",))


def stairs(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    step_height: Param,
    step_depth: Param,
    flights: Sequence[int],
    flight_length: float,
    landing_length: float,
    start_jitter: float = 0.0,
    height_jitter: float = 0.0,
) -> Tile:
    """Straight stair flights along x.

    Args:
        step_height: riser height [m].
        step_depth: tread depth [m].
        flights: +1 ascending, -1 descending, in walking order.
        flight_length: horizontal length of each flight [m]; it holds ``floor(flight_length / depth)`` steps.
        landing_length: flat landing after each flight [m] (in addition to the last tread).
        start_jitter: the first flight starts ``U(0, start_jitter)`` later (whole cells) and the landing
            after it is as much shorter, which moves its risers [m], at most ``landing_length``.
        height_jitter: the tile's riser height is scaled by ``U(1 - j, 1 + j)``, the same for every step
            (so it still ends at level 0). With both jitters 0 (runs made before them) every seed makes
            the same tile.
    """
    rise_h = at_stage(step_height, stage, name="step_height")
    rise_h *= _scale(rng, height_jitter, "height_jitter")
    depth = at_stage(step_depth, stage, name="step_depth")
    if rise_h < 0 or depth <= 2 * spec.resolution:
        raise ValueError(
            f"stairs need step_height >= 0 and step_depth > 2 cells ({2 * spec.resolution} m), "
            f"got {rise_h}, {depth}"
        )
    n_steps = int(np.floor(flight_length / depth + 1e-9))
    x, _ = spec.coords()

    def rise(s: np.ndarray) -> np.ndarray:
        # +1e-9: a point exactly on a riser belongs to the upper tread
        return rise_h * np.minimum(np.floor(s / depth + 1e-9), n_steps)

    profile, _ = flight_profile(
        x,
        spec.pad_length,
        flights,
        n_steps * depth,
        landing_length,
        rise,
        first_offset=_jitter(rng, start_jitter, landing_length, spec.resolution),
    )
    h = np.broadcast_to(profile[None, :], spec.shape)
    return make_tile(spec, h, np.ones(spec.shape, bool), end_height=float(profile[-1]), elements=("stairs",))


def steps(
    stage: int,
    rng: np.random.Generator,
    *,
    spec: TileSpec,
    block_size: Param,
    max_height: Param,
) -> Tile:
    """Random-height square blocks (a field of discrete steps up and down).

    Args:
        block_size: side of each block [m].
        max_height: block heights are uniform in ``[0, max_height]`` [m]; neighbouring blocks differ by at
            most this much.
    """
    size = at_stage(block_size, stage, name="block_size")
    top = at_stage(max_height, stage, name="max_height")
    if size <= 2 * spec.resolution or top < 0:
        raise ValueError(f"steps need block_size > 2 cells and max_height >= 0, got {size}, {top}")
    x, y = spec.coords()
    ix = np.floor((x - spec.pad_length) / size).astype(int)
    iy = np.floor(y / size).astype(int)
    levels = rng.uniform(0.0, top, size=(iy.max() + 1, ix.max() + 1))
    h = np.where((ix >= 0)[None, :], levels[iy[:, None], np.maximum(ix, 0)[None, :]], 0.0)
    return make_tile(spec, h, np.ones(spec.shape, bool), end_height=0.0, elements=("steps",))
