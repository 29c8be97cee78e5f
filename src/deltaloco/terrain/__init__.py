"""Terrain: pure-numpy generators, the training grid, the mixed evaluation courses, a torch height query.

Typical use::

    from deltaloco.config import compose
    from deltaloco.terrain import build_training_grid, build_courses, HeightQuery

    cfg = compose()
    terrain = build_training_grid(cfg.terrain, seed=cfg.seed)       # TerrainMap
    query = HeightQuery.from_terrain(terrain, device="cuda")
    z = query.height_at(xy)                                          # xy (..., 2) [m] -> (...) [m]

See docs/terrain.md for the grid convention and the parameter table.
"""

from deltaloco.terrain.catalog import load_generators, tile_rng, with_params
from deltaloco.terrain.courses import build_courses
from deltaloco.terrain.grid import build_training_grid
from deltaloco.terrain.query import HeightQuery
from deltaloco.terrain.terrain_map import Segment, TerrainMap, TileTable
from deltaloco.terrain.tile import EVAL_ONLY_ELEMENTS, MAX_STAGE, Tile, TileSpec, at_stage

__all__ = [
    "EVAL_ONLY_ELEMENTS",
    "MAX_STAGE",
    "HeightQuery",
    "Segment",
    "TerrainMap",
    "Tile",
    "TileSpec",
    "TileTable",
    "at_stage",
    "build_courses",
    "build_training_grid",
    "load_generators",
    "tile_rng",
    "with_params",
]
