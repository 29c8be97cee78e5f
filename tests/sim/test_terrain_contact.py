"""The heightfield collides as its data says: feet fall into gaps and rest on stone tops."""

import numpy as np

from deltaloco.sim.probe import settle_spheres

RES = 0.02
ORIGIN = (-0.8, -0.6)


def _world(row, col):
    return ORIGIN[0] + col * RES, ORIGIN[1] + row * RES


def test_foot_sphere_falls_into_gap_and_rests_on_stone(robot):
    heights = np.zeros((61, 81), dtype=np.float32)  # rows = y (1.2 m), cols = x (1.6 m)
    heights[:, 50:58] = -0.5  # a 0.14 m wide gap across the field at x in [0.2, 0.34]
    heights[10:20, 15:25] = 0.3  # a 0.18 m x 0.18 m stone, off-centre in both axes
    r = robot.foot_radius
    points = np.array([_world(30, 54), _world(15, 20), _world(45, 20), _world(15, 54)])
    final = settle_spheres(heights=heights, resolution=RES, origin=ORIGIN, xy=points, radius=r, duration=0.6)
    gap, stone, flat, transposed = final[:, 2]
    assert gap < -0.3  # fell into the gap (it would rest at r if the hole were closed)
    assert abs(stone - (0.3 + r)) < 0.01  # on the stone top
    assert abs(flat - r) < 0.01
    # (row 15, col 54) is in the gap column but would be on the stone if rows/cols were swapped
    assert transposed < -0.3
