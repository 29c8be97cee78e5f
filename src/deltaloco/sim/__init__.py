"""Newton simulation wrapper: the ONLY package of deltaloco that imports newton.

Usage (envs)::

    from deltaloco.sim import QuadrupedSim, RobotSpec

    robot = RobotSpec.from_config(cfg.robot)            # conf/robot/<name>.yaml
    sim = QuadrupedSim(robot=robot, heights=terrain.heights, resolution=terrain.resolution,
                       origin=terrain.origin, num_envs=N, device="cuda", sim_dt=0.0025)
    sim.capture()                                        # CUDA graph of one substep (no-op on CPU)
    for _ in range(4):                                   # 100 Hz policy, 400 Hz physics
        sim.substep(sim.q_nom + robot.action_scale * actions)   # (N, 12) q_des [rad]
    sim.root_pos_w, sim.root_quat_w (xyzw), sim.root_lin_vel_w, sim.root_ang_vel_w   # world frame
    sim.joint_pos, sim.joint_vel, sim.joint_torque       # (N, 12)
    sim.foot_pos_w, sim.foot_vel_w, sim.foot_force_w     # (N, 4, 3)
    sim.foot_contact (N, 4) bool, sim.undesired_contact (N, B) bool, sim.body_contact_force (N, B) [N]
    sim.reset(mask, root_pos=..., root_quat=..., root_vel=..., joint_pos=..., joint_vel=...)
    sim.set_friction(mask, mu)                  # feet + terrain sliding friction per env
    sim.set_joint_friction(mask, friction)      # (N, 12) Coulomb joint friction [N m]

Conventions: SI units; quaternions (x, y, z, w); ``root_lin_vel_w`` is the world-frame velocity of
the base ORIGIN (newton's free joint stores the COM velocity, shifted here) and ``root_ang_vel_w``
the world-frame angular velocity. All read-outs are zero-copy torch views updated in place by
``substep``/``reset``; ``reset`` and the randomisers are masked writes without host syncs.
The terrain is one static ``newton.Heightfield`` (data[row, col] = height at (y, x)) shared by all
worlds; each robot is its own newton world, so robots never collide with each other.
"""

from deltaloco.sim.robot import FOOT_ORDER, JOINT_ORDER, NUM_FEET, NUM_JOINTS, RobotSpec
from deltaloco.sim.scene import SceneIndex, build_scene, terrain_height_at
from deltaloco.sim.simulator import QuadrupedSim

__all__ = [
    "FOOT_ORDER",
    "JOINT_ORDER",
    "NUM_FEET",
    "NUM_JOINTS",
    "QuadrupedSim",
    "RobotSpec",
    "SceneIndex",
    "build_scene",
    "terrain_height_at",
]
