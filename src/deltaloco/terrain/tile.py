"""The tile: one generated patch of terrain, and the helpers every generator shares.

Grid convention (the same for tiles, the training grid and the courses): ``heights[i, j]`` is the
surface height [m] at the grid *point* ``(x, y) = (x0 + j * resolution, y0 + i * resolution)``, so rows
run along y and columns along x. A tile of length ``L`` and width ``W`` has ``nx = round(L / res)`` and
``ny = round(W / res)`` points and covers ``[0, L) x [0, W)`` in its own frame; tiles are stitched by
plain concatenation. Every generator starts at the nominal surface level 0 with a flat spawn pad of
``spec.pad_length`` and records the nominal level it ends at (``end_height``), so courses can chain
segments without steps at the joins.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

MAX_STAGE = 10
"""Difficulty stages run 1..MAX_STAGE (paper: 10); stage values interpolate linearly in between."""

EVAL_ONLY_ELEMENTS = frozenset(
    {"terraced_platforms", "elliptical_holes", "elevated_platforms", "curved_gaps"}
)
"""Terrain elements that appear only in the mixed evaluation courses, never in the training grid."""


@dataclass(frozen=True)
class TileSpec:
    """Geometry every generator receives.

    Attributes:
        length: extent along x (walking direction) [m].
        width: extent along y [m].
        resolution: grid spacing, the same in x and y [m].
        pad_length: flat spawn pad at level 0 at the start of the tile [m].
        pit_depth: how far gaps and the space between stones lie below the local surface [m]: a number,
            or a ``(stage_1, stage_10)`` pair interpolated like every difficulty parameter
            (:meth:`pit_depth_at`).
    """

    length: float = 6.0
    width: float = 4.0
    resolution: float = 0.02
    pad_length: float = 1.0
    pit_depth: float | tuple[float, float] = 1.0

    @classmethod
    def from_terrain_config(cls, cfg: Any) -> TileSpec:
        """The training-tile geometry of a ``cfg.terrain`` node (``grid.tile_length``, ``grid.tile_width``,
        ``grid.pad_length``, ``resolution``, ``pit_depth``)."""
        grid = cfg["grid"]
        return cls(
            length=float(grid["tile_length"]),
            width=float(grid["tile_width"]),
            resolution=float(cfg["resolution"]),
            pad_length=float(grid["pad_length"]),
            pit_depth=cfg["pit_depth"],  # validated and normalised by __post_init__
        )

    def __post_init__(self) -> None:
        for name in ("length", "width", "resolution"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TileSpec.{name} must be > 0, got {getattr(self, name)}")
        object.__setattr__(self, "pit_depth", pit_depth_value(self.pit_depth))
        if not 0 <= self.pad_length < self.length:
            raise ValueError(
                f"TileSpec.pad_length must be in [0, length={self.length}), got {self.pad_length}"
            )
        if self.length < 4 * self.resolution or self.width < 4 * self.resolution:
            raise ValueError(f"TileSpec length/width must span at least 4 cells of {self.resolution} m")

    def pit_depth_at(self, stage: int) -> float:
        """Pit depth below the local surface at ``stage`` [m]."""
        return at_stage(self.pit_depth, stage, name="pit_depth")

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)`` number of grid points."""
        return int(round(self.width / self.resolution)), int(round(self.length / self.resolution))

    def coords(self) -> tuple[np.ndarray, np.ndarray]:
        """Tile-frame coordinates of the grid points: ``x (nx,)`` and ``y (ny,)`` [m]."""
        ny, nx = self.shape
        return np.arange(nx) * self.resolution, np.arange(ny) * self.resolution


@dataclass(frozen=True)
class Tile:
    """One generated terrain patch in its own frame (see the module docstring for the grid convention).

    Attributes:
        heights: ``(ny, nx) float32`` surface height [m], nominal start level 0.
        steppable: ``(ny, nx) bool``, True where a foot may land (not a gap, hole or pit).
        resolution: grid spacing [m].
        spawn_xy: spawn point in tile coordinates [m] (on the flat pad).
        spawn_yaw: spawn heading [rad] (0 = +x, the walking direction).
        end_height: nominal surface level at the far (+x) end [m], for chaining tiles into courses.
        elements: names of the terrain elements the tile contains (e.g. ``("stairs",)``).
    """

    heights: np.ndarray
    steppable: np.ndarray
    resolution: float
    spawn_xy: tuple[float, float]
    spawn_yaw: float = 0.0
    end_height: float = 0.0
    elements: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.heights.ndim != 2 or self.heights.shape != self.steppable.shape:
            raise ValueError(
                f"heights and steppable must be equal 2-D shapes, got {self.heights.shape} and {self.steppable.shape}"
            )
        object.__setattr__(self, "heights", _frozen(self.heights.astype(np.float32, copy=False)))
        object.__setattr__(self, "steppable", _frozen(self.steppable.astype(bool, copy=False)))

    @property
    def size(self) -> tuple[float, float]:
        """``(length_x, width_y)`` [m]."""
        ny, nx = self.heights.shape
        return nx * self.resolution, ny * self.resolution


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


def at_stage(value: float | Sequence[float], stage: int, *, name: str = "value") -> float:
    """Value of a difficulty parameter at ``stage``.

    ``value`` is either a constant or a pair ``[stage_1_value, stage_10_value]``, interpolated linearly.
    """
    if not 1 <= int(stage) <= MAX_STAGE:
        raise ValueError(f"stage must be an integer in 1..{MAX_STAGE}, got {stage}")
    if isinstance(value, int | float):
        return float(value)
    pair = list(value)
    if len(pair) != 2:
        raise ValueError(f"{name} must be a number or a [stage_1, stage_{MAX_STAGE}] pair, got {value!r}")
    t = (int(stage) - 1) / (MAX_STAGE - 1)
    return float(pair[0] + t * (pair[1] - pair[0]))


def pit_depth_value(value: Any) -> float | tuple[float, float]:
    """A validated ``pit_depth``: a positive number, or a ``[stage_1, stage_10]`` pair of positive numbers."""
    if isinstance(value, int | float):
        depths: tuple[float, ...] = (float(value),)
    else:
        depths = tuple(float(v) for v in value)
        if len(depths) != 2:
            raise ValueError(
                f"pit_depth must be a number or a [stage_1, stage_{MAX_STAGE}] pair, got {value!r}"
            )
    if not all(d > 0 for d in depths):
        raise ValueError(f"pit_depth must be > 0 at every stage, got {value!r}")
    return depths[0] if len(depths) == 1 else (depths[0], depths[1])


def make_tile(
    spec: TileSpec,
    heights: np.ndarray,
    steppable: np.ndarray,
    *,
    end_height: float,
    elements: tuple[str, ...],
) -> Tile:
    """Wrap arrays into a :class:`Tile`, forcing the flat spawn pad and spawning on it facing +x."""
    x, _ = spec.coords()
    pad = x < spec.pad_length
    heights = np.array(heights, dtype=np.float32)
    steppable = np.array(steppable, dtype=bool)
    heights[:, pad] = 0.0
    steppable[:, pad] = True
    spawn_x = 0.5 * spec.pad_length if spec.pad_length > 0 else 0.0
    return Tile(
        heights=heights,
        steppable=steppable,
        resolution=spec.resolution,
        spawn_xy=(spawn_x, 0.5 * spec.width),
        spawn_yaw=0.0,
        end_height=float(end_height),
        elements=elements,
    )


def flight_profile(
    x: np.ndarray,
    start: float,
    flights: Sequence[int],
    flight_length: float,
    landing_length: float,
    rise,
    first_offset: float = 0.0,
) -> tuple[np.ndarray, float]:
    """Piecewise 1-D height profile of up/down flights separated by flat landings.

    Args:
        x: ``(nx,)`` coordinates [m].
        start: x where the first flight begins [m].
        flights: sign of each flight, +1 up, -1 down (e.g. ``[1, -1]``: up then down).
        flight_length: horizontal length of each flight [m].
        landing_length: flat landing between flights [m].
        rise: function ``s -> height gain`` for the distance ``s (nx,)`` [m] travelled into a flight.
        first_offset: the first flight starts this much later and the landing after it is as much
            shorter, so every later flight stays in place [m], in ``[0, landing_length]``.

    Returns:
        ``h (nx,)`` [m] and the level after the last flight [m].
    """
    if any(f not in (-1, 1) for f in flights):
        raise ValueError(f"flights must be a list of +1 (up) / -1 (down), got {list(flights)}")
    if not 0.0 <= first_offset <= landing_length:
        raise ValueError(
            f"first_offset must be in [0, landing_length={landing_length}] m, got {first_offset}"
        )
    h = np.zeros_like(x, dtype=np.float64)
    level = 0.0
    x0 = start + first_offset
    full = float(rise(np.array([flight_length]))[0])
    for k, sign in enumerate(flights):  # a handful of flights per tile, not a hot loop
        s = np.clip(x - x0, 0.0, flight_length)
        inside = x >= x0
        h = np.where(inside, level + sign * rise(s), h)
        level += sign * full
        x0 += flight_length + landing_length - (first_offset if k == 0 else 0.0)
    return h, level


def smooth_noise(
    rng: np.random.Generator, shape: tuple[int, int], resolution: float, wavelength: float
) -> np.ndarray:
    """Smooth random field in [-1, 1] with features of about ``wavelength`` [m].

    Value noise: uniform values on a lattice of spacing ``wavelength``, blended with smoothstep weights
    (continuous first derivative, so hills have no creases). Returns ``(ny, nx) float64``, rescaled so
    that its largest magnitude is exactly 1.
    """
    if wavelength <= 0:
        raise ValueError(f"wavelength must be > 0, got {wavelength}")
    ny, nx = shape
    cell = wavelength / resolution
    lattice = rng.uniform(-1.0, 1.0, size=(int(ny / cell) + 2, int(nx / cell) + 2))
    u = np.arange(nx) / cell
    v = np.arange(ny) / cell
    iu, iv = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - iu, v - iv
    su, sv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
    a = lattice[np.ix_(iv, iu)]
    b = lattice[np.ix_(iv, iu + 1)]
    c = lattice[np.ix_(iv + 1, iu)]
    d = lattice[np.ix_(iv + 1, iu + 1)]
    top = a + (b - a) * su[None, :]
    bottom = c + (d - c) * su[None, :]
    field_ = top + (bottom - top) * sv[:, None]
    peak = np.abs(field_).max()
    return field_ / peak if peak > 0 else field_
