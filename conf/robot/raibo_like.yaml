# Robot description for deltaloco.sim (every robot-specific number lives here; see docs/robot.md).
# Point `robot.asset=/path/to/own.xml` (MJCF or URDF) at another quadruped with the same fields.
_target_: deltaloco.sim.robot.RobotSpec
name: raibo_like
# null = the bundled asset deltaloco/assets/robots/raibo_like.xml; otherwise an absolute path
asset: null
# joint names in the asset, in deltaloco's order: FL, FR, RL, RR x (hip, thigh, calf)
joint_names: [FL_hip_joint, FL_thigh_joint, FL_calf_joint, FR_hip_joint, FR_thigh_joint, FR_calf_joint,
  RL_hip_joint, RL_thigh_joint, RL_calf_joint, RR_hip_joint, RR_thigh_joint, RR_calf_joint]
# nominal joint configuration q_nom [rad], same order
q_nom: [0.0, 0.85, -1.5, 0.0, 0.85, -1.5, 0.0, 0.85, -1.5, 0.0, 0.85, -1.5]
# PD law tau = clip(kp (q_des - q) - kd qd, +-torque_limit), paper Table I
kp: 100.0  # [N m / rad]
kd: 1.0  # [N m s / rad]
torque_limit: 71.5  # [N m]
action_scale: 0.1  # q_des = q_nom + action_scale * a [rad]
armature: 0.01  # reflected rotor inertia per joint [kg m^2] (guessed)
joint_friction: 0.1  # nominal Coulomb joint friction [N m]; randomised per env by the sim
# foot collision geoms (shape names in the asset), in foot order FL, FR, RL, RR
foot_geoms: [FL_foot, FR_foot, RL_foot, RR_foot]
foot_radius: 0.03  # [m]
base_body: base
# bodies whose contact with the terrain counts as "undesired" (base, hips, thighs, shanks)
undesired_contact_bodies: [base, FL_hip, FR_hip, RL_hip, RR_hip, FL_thigh, FR_thigh, RL_thigh, RR_thigh,
  FL_calf, FR_calf, RL_calf, RR_calf]
# base height above flat ground when standing under q_nom with the PD gains above [m]
# (measured: the legs sag ~3.5 cm from the unloaded height; tests/sim/test_stand.py checks it)
nominal_base_height: 0.43
# base height at which the feet just touch flat ground at q_nom, unloaded (spawn/reset height) [m]
spawn_base_height: 0.47
# sliding friction of every robot geom (feet are randomised per env by the sim)
friction: 0.8
