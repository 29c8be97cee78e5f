encoder:
  label: AME
  _target_: deltaloco.models.ame.AmeEncoder
  embed_dim: 64
  num_heads: 16
  cnn_channels:
  - 16
  kernel_size: 5
  activation: elu
  attention: folded
map:
  tag: 26x16
  rows: 26
  cols: 16
  length_x: 2.0
  length_y: 1.2
  channels: 3
terrain:
  name: standard
  resolution: 0.02
  pit_depth: 1.0
  grid:
    stages:
    - 1
    - 2
    - 3
    - 4
    - 5
    - 6
    - 7
    - 8
    - 9
    - 10
    arrangement: stage_columns
    tile_length: 6.0
    tile_width: 4.0
    pad_length: 1.0
    end_pad_length: 0.5
    border: 1.5
    spawn:
      x: 0.2
      y_fraction: 0.75
      yaw: 0.5
    columns:
      hills: 3
      slope: 3
      stairs: 3
      steps: 3
      rough: 3
      gaps: 3
      stepping_stones: 3
      fine_stepping_stones: 0
      grid_stones: 3
  generators:
    hills:
      _target_: deltaloco.terrain.continuous.hills
      amplitude:
      - 0.02
      - 0.15
      wavelength:
      - 2.0
      - 1.5
      taper: 0.5
    slope:
      _target_: deltaloco.terrain.continuous.slope
      angle:
      - 0.05
      - 0.4
      flights:
      - 1
      - -1
      flight_length: 2.0
      landing_length: 0.5
      start_jitter: 0.3
      grade_jitter: 0.05
    stairs:
      _target_: deltaloco.terrain.continuous.stairs
      step_height:
      - 0.02
      - 0.17
      step_depth:
      - 0.35
      - 0.28
      flights:
      - 1
      - -1
      flight_length: 2.0
      landing_length: 0.6
      start_jitter: 0.3
      height_jitter: 0.05
    steps:
      _target_: deltaloco.terrain.continuous.steps
      block_size:
      - 0.6
      - 0.4
      max_height:
      - 0.02
      - 0.12
    rough:
      _target_: deltaloco.terrain.continuous.rough
      amplitude:
      - 0.005
      - 0.04
      wavelength: 0.15
      taper: 0.1
    gaps:
      _target_: deltaloco.terrain.discrete.gaps
      gap_width:
      - 0.05
      - 0.25
      platform_min:
      - 1.0
      - 0.5
      platform_max:
      - 1.4
      - 0.8
      height_variation:
      - 0.0
      - 0.04
    stepping_stones:
      _target_: deltaloco.terrain.discrete.stepping_stones
      stone_radius:
      - 0.2
      - 0.08
      stone_gap:
      - 0.02
      - 0.14
      jitter: 0.5
      radius_variation: 0.0
      height_variation:
      - 0.0
      - 0.05
      grade: 0.0
    fine_stepping_stones:
      _target_: deltaloco.terrain.discrete.stepping_stones
      stone_radius:
      - 0.1
      - 0.04
      stone_gap:
      - 0.02
      - 0.14
      jitter: 0.5
      radius_variation: 0.0
      height_variation:
      - 0.0
      - 0.05
      grade: 0.0
    grid_stones:
      _target_: deltaloco.terrain.discrete.grid_stones
      stone_size:
      - 0.45
      - 0.18
      stone_gap:
      - 0.02
      - 0.12
      height_variation:
      - 0.0
      - 0.04
      alternate_height: 0.0
  eval_generators:
    terraced_holes:
      _target_: deltaloco.terrain.evaluation.terraced_holes
      terrace_height: 0.1
      terrace_length: 1.5
      hole_semi_major:
      - 0.1
      - 0.22
      hole_aspect:
      - 0.4
      - 0.8
      hole_density: 0.9
      irregularity: 0.25
      margin: 0.3
    curved_gaps:
      _target_: deltaloco.terrain.evaluation.curved_gaps
      gap_width: 0.18
      platform_min: 0.8
      platform_max: 1.1
      curve_amplitude: 0.25
      curve_wavelength: 2.5
  courses:
    width: 4.0
    start_length: 1.5
    end_length: 2.0
    segment_pad: 0.5
    speed: 1.0
    time_factor: 1.5
    border: 1.5
    layout:
      course_1:
      - type: gaps
        stage: 8
        length: 6.0
      - type: stepping_stones
        stage: 8
        length: 6.0
        params:
          jitter: 1.0
          radius_variation: 0.3
      - type: stairs
        stage: 8
        length: 4.5
        params:
          flights:
          - 1
          flight_length: 3.0
      - type: rough
        stage: 1
        length: 2.0
      course_2:
      - type: grid_stones
        stage: 8
        length: 6.0
        params:
          alternate_height: 0.06
      - type: slope
        stage: 7
        length: 4.0
        params:
          flights:
          - -1
          flight_length: 3.0
      - type: stepping_stones
        stage: 8
        length: 6.0
        params:
          grade: -0.06
      - type: rough
        stage: 1
        length: 2.0
      course_3:
      - type: hills
        stage: 8
        length: 4.0
      - type: rough
        stage: 8
        length: 3.0
      - type: stairs
        stage: 8
        length: 3.5
        params:
          flights:
          - 1
          flight_length: 2.5
      - type: terraced_holes
        stage: 8
        length: 6.5
      - type: stairs
        stage: 8
        length: 3.5
        params:
          flights:
          - -1
          flight_length: 2.5
      course_4:
      - type: rough
        stage: 8
        length: 4.0
      - type: stairs
        stage: 8
        length: 3.5
        params:
          flights:
          - 1
          flight_length: 2.5
      - type: curved_gaps
        stage: 8
        length: 7.0
      - type: stairs
        stage: 8
        length: 3.5
        params:
          flights:
          - -1
          flight_length: 2.5
      - type: rough
        stage: 1
        length: 2.0
curriculum:
  _target_: deltaloco.curriculum.StageCurriculum
  name: standard
  num_stages: 10
  initial_stage: 1
  promote_after: 2
  demote_after: 3
  top_reset_prob: 0.2
  top_resample_range:
  - 6
  - 10
  success_ratio: 0.8
  fail_on_termination: true
  sampler:
    _target_: deltaloco.curriculum.AdaptiveTerrainSampler
    _partial_: true
    ema_alpha: 0.02
    temperature: 0.25
    min_prob: 0.02
    success_weight: 0.5
    stage_weight: 0.5
    initial_success: 0.0
logger:
  class_name: deltaloco.rl.logging:NullWriter
env:
  num_envs: 4096
  num_envs_cuda: 4096
  num_envs_cpu: 4
  policy_dt: 0.01
  substeps: 4
  episode_length_s: 4.0
  action_scale: 0.1
  action_clip: 100.0
  solver:
    iterations: 10
    ls_iterations: 10
    nconmax: null
    njmax: 128
    warn_linesearch: false
    terrain_block: 6.0
  cuda_graph: step
  cuda_graph_warmup: 3
  nan_check_interval: 100
  debug: false
  fused_kernels: true
  full_orientation: true
  commands:
    lin_vel_x:
    - 0.3
    - 1.2
    lin_vel_y:
    - -0.3
    - 0.3
    ang_vel_z:
    - -0.5
    - 0.5
  eval_commands:
    lin_vel_x:
    - 1.0
    - 1.0
    lin_vel_y:
    - 0.0
    - 0.0
    ang_vel_z:
    - -0.5
    - 0.5
  map_noise:
    height_std: 0.01
    offset_xy_std: 0.02
    offset_z_std: 0.02
    drift_xy_rate: 0.02
    drift_z_rate: 0.02
    drift_xy_max: 0.05
    drift_z_max: 0.05
    spike_prob: 0.002
    spike_height: 0.3
    missing_prob: 0.01
  proprio_noise:
    projected_gravity: 0.05
    base_ang_vel_b: 0.2
    base_lin_vel_b: 0.1
    joint_pos_rel: 0.01
    joint_vel: 1.5
  terminations:
    base_or_thigh_contact:
      _target_: deltaloco.envs.terminations.base_or_thigh_contact
    fell_into_gap:
      _target_: deltaloco.envs.terminations.fell_into_gap
      params:
        radius: 0.25
        margin: 0.05
        num_points: 8
    bad_orientation:
      _target_: deltaloco.envs.terminations.bad_orientation
      params:
        max_tilt: 1.2
    implausible_state:
      _target_: deltaloco.envs.terminations.implausible_state
      params:
        max_lin_vel: 10.0
        max_ang_vel: 40.0
        max_joint_vel: 150.0
        max_joint_offset: 6.3
    left_field:
      _target_: deltaloco.envs.terminations.left_field
      params:
        margin: 0.0
  randomization:
    joint_friction:
    - 0.0
    - 0.5
    foot_friction:
    - 0.4
    - 1.2
  spawn_clearance: 0.03
  eval_stage: 10
  eval_distance: 3.2
reward:
  negative_scale: 0.1
  failure_penalty: -50.0
  positive:
    lin_vel_tracking:
      _target_: deltaloco.envs.rewards.lin_vel_tracking
      weight: 1.0
      params:
        sigma: 0.25
    ang_vel_tracking:
      _target_: deltaloco.envs.rewards.ang_vel_tracking
      weight: 0.5
      params:
        sigma: 0.25
  negative:
    torque:
      _target_: deltaloco.envs.rewards.torque
      weight: -2.0e-05
    joint_speed:
      _target_: deltaloco.envs.rewards.joint_speed
      weight: -0.0001
    action_smoothness:
      _target_: deltaloco.envs.rewards.action_smoothness
      weight: -0.005
      params:
        second_order: 1.0
    orientation:
      _target_: deltaloco.envs.rewards.orientation
      weight: -1.0
      params:
        tolerance: 0.3
    base_motion:
      _target_: deltaloco.envs.rewards.base_motion
      weight: -0.2
      params:
        roll_pitch_rate: 0.5
    foot_slip:
      _target_: deltaloco.envs.rewards.foot_slip
      weight: -0.5
    prolonged_stance:
      _target_: deltaloco.envs.rewards.prolonged_stance
      weight: -2.0
      params:
        threshold: 0.4
        min_command: 0.1
    undesired_contacts:
      _target_: deltaloco.envs.rewards.undesired_contacts
      weight: -1.0
    foot_edge:
      _target_: deltaloco.envs.rewards.foot_edge
      weight: -1.0
      params:
        radius: 0.04
        num_points: 8
    foot_in_gap:
      _target_: deltaloco.envs.rewards.foot_in_gap
      weight: -2.0
robot:
  _target_: deltaloco.sim.robot.RobotSpec
  name: raibo_like
  asset: null
  joint_names:
  - FL_hip_joint
  - FL_thigh_joint
  - FL_calf_joint
  - FR_hip_joint
  - FR_thigh_joint
  - FR_calf_joint
  - RL_hip_joint
  - RL_thigh_joint
  - RL_calf_joint
  - RR_hip_joint
  - RR_thigh_joint
  - RR_calf_joint
  q_nom:
  - 0.0
  - 0.85
  - -1.5
  - 0.0
  - 0.85
  - -1.5
  - 0.0
  - 0.85
  - -1.5
  - 0.0
  - 0.85
  - -1.5
  kp: 100.0
  kd: 1.0
  torque_limit: 71.5
  action_scale: 0.1
  armature: 0.01
  joint_friction: 0.1
  foot_geoms:
  - FL_foot
  - FR_foot
  - RL_foot
  - RR_foot
  foot_radius: 0.03
  base_body: base
  undesired_contact_bodies:
  - base
  - FL_hip
  - FR_hip
  - RL_hip
  - RR_hip
  - FL_thigh
  - FR_thigh
  - RL_thigh
  - RR_thigh
  - FL_calf
  - FR_calf
  - RL_calf
  - RR_calf
  nominal_base_height: 0.43
  spawn_base_height: 0.47
  friction: 0.8
resume: null
train:
  max_iterations: 30000
  runs_dir: runs/gpu
  run_name: ame-26x16-standard-4096env-s0
  if_exists: new
  eval_interval: 50
  evaluator:
    _target_: deltaloco.envs.locomotion_env.Stage10Evaluator
  max_wall_s: 480
  print_every: 5
  verbose: false
  compile: null
  compile_scope: encoder
  matmul_precision: highest
  init_at_random_ep_len: false
  runner:
    num_steps_per_env: 24
    save_interval: 500
    check_for_nan: false
    obs_groups:
      actor:
      - policy
      critic:
      - critic
    algorithm:
      class_name: deltaloco.rl.ppo:SmoothPPO
      smoothness_coef: 0.01
      share_encoder: true
      mini_batches: envs
      num_learning_epochs: 5
      num_mini_batches: 4
      clip_param: 0.2
      gamma: 0.99
      lam: 0.95
      value_loss_coef: 1.0
      entropy_coef: 0.005
      learning_rate: 0.001
      max_grad_norm: 1.0
      optimizer: adam
      use_clipped_value_loss: true
      schedule: adaptive
      desired_kl: 0.01
      max_learning_rate: null
      batch_buffers: true
      joint_encoder_pass: true
    actor:
      class_name: deltaloco.models.terrain_model:TerrainModel
      hidden_dims:
      - 256
      - 128
      activation: elu
      obs_normalization: true
      distribution_cfg:
        class_name: rsl_rl.modules:GaussianDistribution
        init_std: 3.0
        std_type: scalar
      encoder_cfg:
        label: AME
        _target_: deltaloco.models.ame.AmeEncoder
        embed_dim: 64
        num_heads: 16
        cnn_channels:
        - 16
        kernel_size: 5
        activation: elu
        attention: folded
      map_rows: 26
      map_cols: 16
      map_length_x: 2.0
      map_length_y: 1.2
    critic:
      class_name: deltaloco.models.terrain_model:TerrainModel
      hidden_dims:
      - 512
      - 256
      - 128
      activation: elu
      obs_normalization: true
      encoder_cfg:
        label: AME
        _target_: deltaloco.models.ame.AmeEncoder
        embed_dim: 64
        num_heads: 16
        cnn_channels:
        - 16
        kernel_size: 5
        activation: elu
        attention: folded
      map_rows: 26
      map_cols: 16
      map_length_x: 2.0
      map_length_y: 1.2
seed: 0
device: auto
