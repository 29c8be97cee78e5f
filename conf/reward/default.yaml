# Reward terms (deltaloco.envs.rewards), RAIBO2-style positive--negative composition:
#   r = r_pos * exp(negative_scale * r_neg) + failure_penalty * failed
# with every weighted term averaged over the 4 physics substeps of a policy step.
# Each entry: _target_ (the term function), weight (>= 0 positive, <= 0 negative), params (keyword args).
# The paper gives the structure, not the weights: the weights below are this implementation's choice.
negative_scale: 0.1
failure_penalty: -50.0

positive:
  lin_vel_tracking:
    _target_: deltaloco.envs.rewards.lin_vel_tracking
    weight: 1.0
    params: {sigma: 0.25}        # [m^2/s^2]
  ang_vel_tracking:
    _target_: deltaloco.envs.rewards.ang_vel_tracking
    weight: 0.5
    params: {sigma: 0.25}        # [rad^2/s^2]

negative:
  torque:
    _target_: deltaloco.envs.rewards.torque
    weight: -2.0e-5              # per (N m)^2
  joint_speed:
    _target_: deltaloco.envs.rewards.joint_speed
    weight: -1.0e-4              # per (rad/s)^2
  action_smoothness:
    _target_: deltaloco.envs.rewards.action_smoothness
    weight: -5.0e-3
    params: {second_order: 1.0}
  orientation:                   # relaxed posture: only tilt beyond 0.3 rad costs
    _target_: deltaloco.envs.rewards.orientation
    weight: -1.0
    params: {tolerance: 0.3}     # [rad]
  base_motion:
    _target_: deltaloco.envs.rewards.base_motion
    weight: -0.2
    params: {roll_pitch_rate: 0.5}
  foot_slip:
    _target_: deltaloco.envs.rewards.foot_slip
    weight: -0.5                 # per (m/s)^2 per stance foot
  prolonged_stance:
    _target_: deltaloco.envs.rewards.prolonged_stance
    weight: -2.0                 # per second over the threshold, per foot
    params: {threshold: 0.4, min_command: 0.1}
  undesired_contacts:            # base, thighs, shanks (base/thigh also end the episode)
    _target_: deltaloco.envs.rewards.undesired_contacts
    weight: -1.0
  foot_edge:
    _target_: deltaloco.envs.rewards.foot_edge
    weight: -1.0
    params: {radius: 0.04, num_points: 8}   # [m]
  foot_in_gap:
    _target_: deltaloco.envs.rewards.foot_in_gap
    weight: -2.0
