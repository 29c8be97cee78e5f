"""Velocity conventions: world-frame origin velocity and angular velocity, foot point velocities."""

import math

import torch

from deltaloco.sim import QuadrupedSim


def test_known_root_velocity_is_reported_and_integrates(flat_sim: QuadrupedSim):
    sim = flat_sim
    n = sim.num_envs
    state = sim.initial_state
    state["root_pos"][:, 2] += 1.0  # airborne: no contact during the check
    half = math.sqrt(0.5)
    state["root_quat"] = torch.tensor([[0.0, 0.0, math.sin(0.3), math.cos(0.3)]] * n)
    state["root_quat"][1] = torch.tensor([half, 0.0, 0.0, half])
    vel = torch.tensor([[0.7, -0.4, 0.3, 0.5, -1.0, 2.0]] * n)
    vel[2] = torch.tensor([-1.0, 0.2, 0.0, 0.0, 0.0, 0.0])
    state["root_vel"] = vel
    sim.reset(torch.ones(n, dtype=torch.bool), **state)
    torch.testing.assert_close(sim.root_lin_vel_w, vel[:, :3], rtol=0, atol=1e-5)
    torch.testing.assert_close(sim.root_ang_vel_w, vel[:, 3:], rtol=0, atol=1e-5)

    p0, v0 = sim.root_pos_w.clone(), sim.root_lin_vel_w.clone()
    f0, fv0 = sim.foot_pos_w.clone(), sim.foot_vel_w.clone()
    q_des = sim.joint_pos.clone()
    sim.substep(q_des)
    dt = sim.sim_dt
    # central estimate: the displacement over one step matches the mean of the reported velocities
    torch.testing.assert_close((sim.root_pos_w - p0) / dt, 0.5 * (v0 + sim.root_lin_vel_w), rtol=0, atol=0.02)
    foot_fd = (sim.foot_pos_w - f0) / dt
    torch.testing.assert_close(foot_fd, 0.5 * (fv0 + sim.foot_vel_w), rtol=0, atol=0.05)
    # the spinning envs' feet move very differently from the base, so the check has teeth
    assert (foot_fd[0] - (sim.root_pos_w[0] - p0[0]) / dt).norm(dim=-1).min() > 0.2
