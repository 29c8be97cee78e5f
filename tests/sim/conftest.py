"""Shared (session-scoped) simulators: building and compiling costs far more than stepping."""

from __future__ import annotations

import numpy as np
import pytest

from deltaloco.config import compose
from deltaloco.sim import QuadrupedSim, RobotSpec

NUM_ENVS = 4


@pytest.fixture(scope="session")
def robot() -> RobotSpec:
    return RobotSpec.from_config(compose().robot)


@pytest.fixture(scope="session")
def flat_sim(robot) -> QuadrupedSim:
    """4 robots on a small flat heightfield (3 m x 2 m, 5 cm cells), graph-captured."""
    heights = np.zeros((41, 61), dtype=np.float32)
    sim = QuadrupedSim(robot=robot, heights=heights, resolution=0.05, origin=(-1.5, -1.0), num_envs=NUM_ENVS)
    sim.capture()
    return sim
