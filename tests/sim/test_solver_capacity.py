"""The solver's capacity options reach mujoco_warp, are validated, and a robot still stands with them."""

import numpy as np
import pytest
import torch

from deltaloco.sim import QuadrupedSim


def _sim(robot, **kw):
    heights = np.zeros((21, 31), dtype=np.float32)
    return QuadrupedSim(robot=robot, heights=heights, resolution=0.05, origin=(-0.75, -0.5), num_envs=2, **kw)


def test_njmax_reaches_mujoco_warp_and_a_robot_stands(robot):
    sim = _sim(robot, njmax=96, iterations=10, ls_iterations=5)
    assert sim.solver.mjw_data.njmax == 96
    q_des = sim.q_nom.expand(2, -1)
    for _ in range(400):  # 1 s at 400 Hz under nominal targets
        sim.substep(q_des)
    z = sim.root_pos_w[:, 2]
    assert torch.all((z > robot.nominal_base_height - 0.04) & (z < robot.nominal_base_height + 0.04))
    assert torch.all(sim.foot_contact)
    assert int(sim.solver.mjw_data.nefc.numpy().max()) <= 96


@pytest.mark.parametrize("kw", [{"njmax": 0}, {"nconmax": -1}, {"iterations": 0}, {"ls_iterations": 1.5}])
def test_bad_capacities_are_refused(robot, kw):
    with pytest.raises(ValueError, match="positive int"):
        _sim(robot, **kw)
