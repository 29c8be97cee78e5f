"""Per-env friction randomisation writes only the masked envs, without touching the others."""

import torch

from deltaloco.sim import QuadrupedSim


def test_foot_and_joint_friction_are_per_env(flat_sim: QuadrupedSim, robot):
    sim = flat_sim
    n = sim.num_envs
    geom0 = sim.geom_friction().clone()
    mask = torch.tensor([True, False, True, False])
    mu = torch.tensor([0.3, 5.0, 1.2, 5.0])
    sim.set_friction(mask, mu)
    geom = sim.geom_friction()
    changed = geom != geom0
    assert not changed[~mask].any()
    # per masked world: 4 foot geoms + the terrain change, to mu; nothing else
    terrain_and_feet = changed[mask].sum(dim=1)
    assert torch.equal(terrain_and_feet, torch.tensor([5, 5]))
    for env in (0, 2):
        assert torch.allclose(geom[env][changed[env]], mu[env].expand(5))

    friction = torch.arange(n * 12, dtype=torch.float32).reshape(n, 12) * 0.01
    before = sim.dof_frictionloss().clone()
    sim.set_joint_friction(mask, friction)
    after = sim.dof_frictionloss()
    torch.testing.assert_close(after[mask], friction[mask])
    assert torch.equal(after[~mask], before[~mask])
    torch.testing.assert_close(before, torch.full_like(before, robot.joint_friction))
    # restore the nominal values for the other tests sharing this simulator
    everyone = torch.ones(n, dtype=torch.bool)
    sim.set_friction(everyone, torch.full((n,), robot.friction))
    sim.set_joint_friction(everyone, torch.full((n, 12), robot.joint_friction))


def test_heightfield_and_solver_cap_prints_are_off_but_capacity_warnings_stay(flat_sim: QuadrupedSim, robot):
    import mujoco_warp as mjw
    import numpy as np

    flags = int(flat_sim.solver.mjw_model.opt.warn_overflow)
    assert flags & int(mjw.OverflowType.HFIELD) == 0
    assert flags & int(mjw.OverflowType.LS_ITERATIONS) == 0  # off by default (floods GPU logs early on)
    assert flags & int(mjw.OverflowType.ITERATIONS) == 0  # the same; Sim/solver_iteration_cap counts it
    assert flags & int(mjw.OverflowType.NEFC)  # running out of constraint rows is still reported
    loud = QuadrupedSim(
        robot=robot,
        heights=np.zeros((21, 21), dtype=np.float32),
        resolution=0.05,
        origin=(-0.5, -0.5),
        num_envs=1,
        warn_linesearch=True,
        warn_iterations=True,
    )
    assert int(loud.solver.mjw_model.opt.warn_overflow) & int(mjw.OverflowType.LS_ITERATIONS)
    assert int(loud.solver.mjw_model.opt.warn_overflow) & int(mjw.OverflowType.ITERATIONS)
