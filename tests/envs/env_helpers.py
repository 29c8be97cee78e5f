"""The small CPU env of the env tests: two stages (1 and 10) of 3 x 2 m tiles, 5 cm cells."""

import torch

from deltaloco.config import compose
from deltaloco.envs import make_env

SMALL_TERRAIN = (
    "terrain.grid.stages=[1,10]",
    "terrain.grid.tile_length=3.0",
    "terrain.grid.tile_width=2.0",
    "terrain.grid.border=0.5",
    "terrain.resolution=0.05",
)


def small_env(num_envs: int, *overrides: str):  # noqa: ANN201 - a LocomotionEnv
    """A :func:`deltaloco.envs.make_env` env on the small terrain, seeded (torch seed 0)."""
    cfg = compose([*SMALL_TERRAIN, *overrides])
    torch.manual_seed(0)
    return make_env(cfg, "cpu", num_envs=num_envs)
