import pytest

from deltaloco.config import compose
from deltaloco.terrain import TileSpec, load_generators

SMALL_GRID = [
    "terrain.grid.stages=[1,10]",
    "terrain.grid.tile_length=5.0",
    "terrain.grid.tile_width=1.0",
    "terrain.grid.border=0.5",
]


@pytest.fixture(scope="session")
def terrain_cfg():
    return compose().terrain


@pytest.fixture(scope="session")
def small_grid_overrides():
    """Overrides that shrink the training grid to two stage rows of 5 m x 1 m tiles."""
    return list(SMALL_GRID)


@pytest.fixture(scope="session")
def small_grid_cfg():
    return compose(SMALL_GRID).terrain


@pytest.fixture(scope="session")
def generators(terrain_cfg):
    return load_generators(terrain_cfg.generators)


@pytest.fixture(scope="session")
def spec(terrain_cfg):
    """A full-size training tile (6 m x 4 m at the configured resolution)."""
    g = terrain_cfg.grid
    return TileSpec(
        length=g.tile_length,
        width=g.tile_width,
        resolution=terrain_cfg.resolution,
        pad_length=g.pad_length,
        pit_depth=terrain_cfg.pit_depth,
    )
