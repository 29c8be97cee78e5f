# The locomotion VecEnv (deltaloco.envs.LocomotionEnv), built by deltaloco.envs.make_env(cfg, device).
# Timing from the paper: 100 Hz policy, 4 substeps at 400 Hz, 4.0 s episodes, q_des = q_nom + 0.1 a.
# num_envs: null -> num_envs_cuda on a GPU, num_envs_cpu on the CPU (tests and smoke runs).
num_envs: null
num_envs_cuda: 4096
num_envs_cpu: 4
policy_dt: 0.01            # [s]
substeps: 4                # physics steps of policy_dt / substeps = 0.0025 s each
episode_length_s: 4.0      # [s]
action_scale: 0.1          # alpha_a [rad per unit action]
action_clip: 100.0         # |a| bound before scaling (a safety net against NaN-producing actions)
# MuJoCo (mujoco_warp) solver of newton's SolverMuJoCo: newton solver, implicitfast, pyramidal cones.
# nconmax: contact slots per world, pooled over all worlds (null = newton's estimate, 128; it cannot go below
# the 110 contacts of the built state). njmax: constraint rows per world; measured on the training grid
# under random actions of std 3 (python -m deltaloco.bench solver-load, results/bench/solver_load.md):
# mean 46, p99.9 64, max 68 (81 in an earlier 16-env run), so 128; rows beyond it would be dropped for that
# world and are logged as Sim/overflow_constraints. iterations / ls_iterations: the smallest caps that leave
# the physics at a 100/50 reference's within float rounding in a drop, a walk and a std-3 exploration
# rollout (python -m deltaloco.bench solver-accuracy, results/bench/solver_accuracy.md; 10/10 = 20/10 to
# the bit there, 6/10 is off by 0.06-0.11 rad/s in one step); docs/environment.md "Solver capacity and settings".
solver:
  iterations: 10
  ls_iterations: 10
  nconmax: null
  njmax: 128
  warn_linesearch: false   # true: mujoco_warp prints when a world's line search hits ls_iterations
  warn_iterations: false   # true: mujoco_warp prints when a world's solve hits iterations
  # [m] the terrain is simulated as heightfield blocks of this side (null: one heightfield, as runs made
  # before this option): far from one big heightfield's centre mujoco_warp's contacts blow up
  # (docs/environment.md "Terrain blocks")
  terrain_block: 6.0
# "auto" (= "step" on cuda, "physics" elsewhere), "off", "physics" (each substep replayed as a warp graph:
# a CUDA graph on cuda, warp's launch list on the CPU, bit-identical to eager stepping) or "step" (cuda
# only: the whole step, and the evaluation step, each one CUDA graph; a failed capture falls back to
# "physics", logged). Belongs to the invocation: a resumed run takes the resuming command's.
# See docs/environment.md.
cuda_graph: auto
cuda_graph_warmup: 3       # plain steps before capture
nan_check_interval: 100    # on cuda, check observations for NaN every k steps (every step on cpu)
debug: false               # true: NaN check every step on every device

# warp kernels for both elevation maps, the per-substep state update and the reward terms (false: the torch
# reference; the same numbers to float32 rounding, docs/environment.md)
fused_kernels: true
full_orientation: true     # map points in the full base frame (false: heading frame, see docs/environment.md)

# Training command distribution, drawn once per episode (uniform) [m/s, m/s, rad/s]. Our choice: the
# paper gives only the evaluation protocol. v_x stays >= 0.3 m/s so that the curriculum's success rule
# (displacement >= ratio * |v_cmd| * t) cannot be met by standing still on a hard tile.
commands:
  lin_vel_x: [0.3, 1.2]
  lin_vel_y: [-0.3, 0.3]
  ang_vel_z: [-0.5, 0.5]
# Paper's stage-10 evaluation: v_x = 1.0 m/s, v_y = 0, omega_z ~ U(-0.5, 0.5) rad/s.
eval_commands:
  lin_vel_x: [1.0, 1.0]
  lin_vel_y: [0.0, 0.0]
  ang_vel_z: [-0.5, 0.5]

# Actor-only elevation-map noise (deltaloco.maps.noise.MapNoise); the critic sees the clean map.
map_noise:
  height_std: 0.01         # [m] per cell per step
  offset_xy_std: 0.02      # [m] per episode
  offset_z_std: 0.02       # [m] per episode
  drift_xy_rate: 0.02      # [m/sqrt(s)] random walk
  drift_z_rate: 0.02       # [m/sqrt(s)]
  drift_xy_max: 0.05       # [m]
  drift_z_max: 0.05        # [m]
  spike_prob: 0.002        # per cell per step
  spike_height: 0.3        # [m]
  missing_prob: 0.01       # per cell per step, filled by 3x3 valid-neighbour mean
# Actor-only proprioception noise: U(-s, s) per term, in the term's unit.
proprio_noise:
  projected_gravity: 0.05
  base_ang_vel_b: 0.2      # [rad/s]
  base_lin_vel_b: 0.1      # [m/s]
  joint_pos_rel: 0.01      # [rad]
  joint_vel: 1.5           # [rad/s]

# Failure conditions (deltaloco.envs.terminations); the time-out at episode_length_s is separate.
terminations:
  base_or_thigh_contact:
    _target_: deltaloco.envs.terminations.base_or_thigh_contact
  fell_into_gap:
    _target_: deltaloco.envs.terminations.fell_into_gap
    params: {radius: 0.25, margin: 0.05, num_points: 8}    # [m]
  bad_orientation:
    _target_: deltaloco.envs.terminations.bad_orientation
    params: {max_tilt: 1.2}                                 # [rad]
  # solver blow-up guard, far above anything the robot does (docs/environment.md "Terminations")
  implausible_state:
    _target_: deltaloco.envs.terminations.implausible_state
    params: {max_lin_vel: 10.0, max_ang_vel: 40.0, max_joint_vel: 150.0, max_joint_offset: 6.3}  # m/s, rad/s, rad/s, rad
  # the base left its tile's field: the terrain of its stage around the tile (docs/terrain.md "Fields")
  left_field:
    _target_: deltaloco.envs.terminations.left_field
    params: {margin: 0.0}                                   # [m]

# Per-env randomisation at reset (uniform ranges).
randomization:
  joint_friction: [0.0, 0.5]   # [N m] Coulomb friction of every joint
  foot_friction: [0.4, 1.2]    # friction coefficient of the feet ("slip" randomisation)

spawn_clearance: 0.03      # [m] added to the robot's nominal base height above the spawn point
# Stage-10 evaluation (paper): success = no failure and >= eval_distance of body-forward travel in 4 s.
eval_stage: 10
eval_distance: 3.2         # [m]
