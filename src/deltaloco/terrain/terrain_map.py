"""The merged heightfield handed to the simulator, the elevation map and the curriculum.

``heights[i, j]`` is the surface height [m] at world ``(origin[0] + j * resolution, origin[1] + i *
resolution)`` (rows along y, columns along x; a vertex grid, as Newton's/MuJoCo's heightfields are). For
``newton.Heightfield``: ``nrow, ncol = heights.shape``, ``hx = (ncol - 1) * resolution / 2``, ``hy =
(nrow - 1) * resolution / 2``, placed with its centre at ``origin + (hx, hy)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from deltaloco.terrain.tile import EVAL_ONLY_ELEMENTS, MAX_STAGE


@dataclass(frozen=True)
class Segment:
    """A stretch of one tile built by one generator call (training tiles have one; courses several).

    Attributes:
        tile: index into the tile table.
        x_start, x_end: world x range [m].
        type_name: generator entry that built it.
        stage: difficulty stage used.
        elements: terrain element names it contains.
    """

    tile: int
    x_start: float
    x_end: float
    type_name: str
    stage: int
    elements: tuple[str, ...]

    @property
    def eval_only(self) -> bool:
        return bool(EVAL_ONLY_ELEMENTS.intersection(self.elements))


@dataclass(frozen=True)
class TileTable:
    """Per-tile metadata, ``T`` tiles (numpy; use :meth:`as_torch` for the curriculum).

    Attributes:
        origin_xy: ``(T, 2) float64`` world xy of the tile's first grid point [m].
        size_xy: ``(T, 2) float64`` tile extent (length along x, width along y) [m].
        type_index: ``(T,) int64`` index into ``TerrainMap.type_names``.
        stage: ``(T,) int64`` stage 1..10 (0 for evaluation courses).
        column: ``(T,) int64`` which of the type's columns (0 unless a type has several).
        spawn_xy: ``(T, 2) float64`` world spawn point [m] (middle of the flat pad).
        spawn_yaw: ``(T,) float64`` spawn heading [rad], 0 = +x.
        spawn_z: ``(T,) float64`` terrain height at the spawn point [m].
        finish_x: ``(T,) float64`` world x of the finish line [m] (courses; NaN for training tiles).
        time_limit: ``(T,) float64`` course time limit [s] (NaN for training tiles).
        field_lo, field_hi: ``(T, 2) float64`` world corners of the tile's *field* [m]: the rectangle of
            terrain a robot spawned on the tile may walk on (terrain of its stage; an evaluation field);
            the ``left_field`` termination ends an episode whose base leaves it.
        spawn_range: ``(T, 3) float64`` half-ranges of the uniform spawn offsets from ``spawn_xy`` and
            ``spawn_yaw``: ``(dx [m], dy [m], dyaw [rad])``, all on the flat pad (zeros: a fixed spawn).
    """

    origin_xy: np.ndarray
    size_xy: np.ndarray
    type_index: np.ndarray
    stage: np.ndarray
    column: np.ndarray
    spawn_xy: np.ndarray
    spawn_yaw: np.ndarray
    spawn_z: np.ndarray
    finish_x: np.ndarray
    time_limit: np.ndarray
    field_lo: np.ndarray
    field_hi: np.ndarray
    spawn_range: np.ndarray

    def __len__(self) -> int:
        return int(self.type_index.shape[0])

    def as_torch(self, device="cpu") -> dict:
        """Every field as a torch tensor on ``device`` (float32 / int64)."""
        import torch

        out = {}
        for name in self.__dataclass_fields__:
            a = getattr(self, name)
            dtype = torch.int64 if a.dtype.kind in "iu" else torch.float32
            out[name] = torch.as_tensor(a, dtype=dtype, device=device)
        return out


@dataclass(frozen=True)
class TerrainMap:
    """One static heightfield plus the tiles and segments it is made of.

    Attributes:
        heights: ``(ny, nx) float32`` [m].
        steppable: ``(ny, nx) bool``.
        resolution: grid spacing [m].
        origin: world ``(x0, y0)`` of ``heights[0, 0]`` [m].
        tiles: per-tile metadata.
        type_names: names indexed by ``tiles.type_index``.
        segments: every generator call's footprint and elements.
        tile_lookup: ``(num_types, MAX_STAGE + 1, max_columns) int64`` tile index by (type, stage,
            column), -1 where there is none; the curriculum indexes it on torch.
    """

    heights: np.ndarray
    steppable: np.ndarray
    resolution: float
    origin: tuple[float, float]
    tiles: TileTable
    type_names: tuple[str, ...]
    segments: tuple[Segment, ...]
    tile_lookup: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """World ``(x_min, x_max, y_min, y_max)`` covered by the grid points [m]."""
        ny, nx = self.heights.shape
        x0, y0 = self.origin
        return x0, x0 + (nx - 1) * self.resolution, y0, y0 + (ny - 1) * self.resolution

    def elements(self) -> set[str]:
        """All terrain element names present."""
        return {e for s in self.segments for e in s.elements}

    def tile_index(self, type_name: str, stage: int, column: int = 0) -> int:
        """Index of the tile of ``type_name`` at ``stage`` (and ``column``); ValueError naming valid choices."""
        if type_name not in self.type_names:
            raise ValueError(f"unknown terrain type {type_name!r}; valid: {list(self.type_names)}")
        t = self.type_names.index(type_name)
        if not 0 <= stage <= MAX_STAGE or not 0 <= column < self.tile_lookup.shape[2]:
            idx = -1
        else:
            idx = int(self.tile_lookup[t, stage, column])
        if idx < 0:
            valid = [(int(s), int(c)) for s, c in np.argwhere(self.tile_lookup[t] >= 0)]
            raise ValueError(
                f"no {type_name!r} tile at stage {stage}, column {column}; valid (stage, column): {valid}"
            )
        return idx


def assemble(
    blocks: list[list[tuple[np.ndarray, np.ndarray]]],
    *,
    resolution: float,
    border: float,
    border_height: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """Stitch a rows x columns layout of equal-height ``(heights, steppable)`` blocks and add a flat border.

    Returns ``heights (ny, nx)``, ``steppable (ny, nx)`` and the world origin of ``[0, 0]``, chosen so that
    the first block's first point is at world (0, 0).
    """
    b = int(round(border / resolution))
    h = np.block([[blk[0] for blk in row] for row in blocks]).astype(np.float32)
    s = np.block([[blk[1] for blk in row] for row in blocks]).astype(bool)
    h = np.pad(h, b, mode="constant", constant_values=border_height)
    s = np.pad(s, b, mode="constant", constant_values=True)
    return h, s, (-b * resolution, -b * resolution)


def build_lookup(type_index: np.ndarray, stage: np.ndarray, column: np.ndarray, num_types: int) -> np.ndarray:
    """``(num_types, MAX_STAGE + 1, max_columns)`` table of tile indices, -1 where empty."""
    lookup = np.full((num_types, MAX_STAGE + 1, int(column.max()) + 1), -1, dtype=np.int64)
    lookup[type_index, stage, column] = np.arange(type_index.shape[0])
    return lookup


def nearest_height(
    heights: np.ndarray, origin: tuple[float, float], resolution: float, xy: np.ndarray
) -> np.ndarray:
    """Height at the grid point nearest to each ``xy (T, 2)`` [m] (numpy; for spawn heights)."""
    ny, nx = heights.shape
    j = np.clip(np.rint((xy[:, 0] - origin[0]) / resolution).astype(int), 0, nx - 1)
    i = np.clip(np.rint((xy[:, 1] - origin[1]) / resolution).astype(int), 0, ny - 1)
    return heights[i, j].astype(np.float64)
