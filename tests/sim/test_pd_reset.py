"""PD law, random actions, masked resets."""

import torch

from deltaloco.sim import QuadrupedSim


def test_pd_torque_formula_and_clip(flat_sim: QuadrupedSim, robot):
    sim = flat_sim
    n = sim.num_envs
    g = torch.Generator().manual_seed(1)
    start = sim.initial_state
    start["joint_pos"] = sim.q_nom + 0.2 * torch.randn(n, 12, generator=g)
    start["joint_vel"] = 3.0 * torch.randn(n, 12, generator=g)
    sim.reset(torch.ones(n, dtype=torch.bool), **start)
    q_des = sim.q_nom + 0.3 * torch.randn(n, 12, generator=g)
    q_des[0, :6] += torch.tensor([2.0, -2.0, 1.5, -1.5, 0.9, -0.9])  # errors beyond the clip
    sim.substep(q_des)
    raw = robot.kp * (q_des - start["joint_pos"]) - robot.kd * start["joint_vel"]
    expected = raw.clamp(-robot.torque_limit, robot.torque_limit)
    torch.testing.assert_close(sim.joint_torque, expected, rtol=1e-5, atol=1e-4)
    assert (raw.abs() > robot.torque_limit).sum() >= 6
    assert sim.joint_torque.abs().max() <= robot.torque_limit


def test_random_actions_finite_and_masked_reset(flat_sim: QuadrupedSim, robot):
    sim = flat_sim
    n = sim.num_envs
    everyone = torch.ones(n, dtype=torch.bool)
    initial = sim.initial_state
    sim.reset(everyone, **initial)
    g = torch.Generator().manual_seed(0)
    for _ in range(300):
        sim.substep(sim.q_nom + robot.action_scale * torch.randn(n, 12, generator=g))
    views = [sim.root_pos_w, sim.root_quat_w, sim.root_lin_vel_w, sim.root_ang_vel_w, sim.joint_pos]
    views += [sim.joint_vel, sim.joint_torque, sim.foot_pos_w, sim.foot_vel_w, sim.foot_force_w]
    assert all(torch.isfinite(v).all() for v in views)
    before = sim.snapshot()
    assert not torch.equal(before["joint_pos"], initial["joint_pos"])

    mask = torch.tensor([True, False, True, False])
    sim.reset(mask, **initial)
    after = sim.snapshot()
    for key in after:
        torch.testing.assert_close(after[key][mask], initial[key][mask], rtol=0, atol=1e-6)
        assert torch.equal(after[key][~mask], before[key][~mask]), key
    assert torch.all(sim.joint_torque[mask] == 0) and not sim.foot_contact[mask].any()

    # a reset env then evolves exactly like a freshly reset one: same actions, same trajectory
    sim.reset(everyone, **initial)
    q_des = sim.q_nom.expand(n, -1)
    for _ in range(20):
        sim.substep(q_des)
    torch.testing.assert_close(sim.joint_pos[1:], sim.joint_pos[:1].expand(n - 1, -1), rtol=0, atol=1e-6)
