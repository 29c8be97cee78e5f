"""The robot stands on flat ground under q_nom for 2 s."""

import torch

from deltaloco.sim import QuadrupedSim


def _projected_gravity_z(quat_xyzw: torch.Tensor) -> torch.Tensor:
    # z component of the world -z axis expressed in the base frame
    x, y = quat_xyzw[:, 0], quat_xyzw[:, 1]
    return -(1.0 - 2.0 * (x * x + y * y))


def test_stands_two_seconds(flat_sim: QuadrupedSim, robot):
    sim = flat_sim
    sim.reset(torch.ones(sim.num_envs, dtype=torch.bool), **sim.initial_state)
    q_des = sim.q_nom.expand(sim.num_envs, -1)
    for _ in range(800):  # 2 s at 400 Hz
        sim.substep(q_des)
    height = sim.root_pos_w[:, 2]
    assert torch.all(
        (height > robot.nominal_base_height - 0.04) & (height < robot.nominal_base_height + 0.04)
    )
    assert torch.all(_projected_gravity_z(sim.root_quat_w) < -0.97)  # tilt < ~14 deg
    assert torch.all(sim.foot_contact)
    assert not sim.undesired_contact.any()
    # the feet carry the weight: vertical foot forces sum to m g within 10 %
    total_mass = float(sim.model.body_mass.numpy().sum()) / sim.num_envs
    fz = sim.foot_force_w[..., 2].sum(dim=1)
    torch.testing.assert_close(fz, torch.full_like(fz, total_mass * 9.81), rtol=0.1, atol=0.0)
    assert torch.all(sim.foot_pos_w[..., 2] < robot.foot_radius + 0.01)
