# @package _global_
# Training entry point settings (python -m deltaloco.train; docs/training.md). Global package so that
# `resume=<run dir>` is a top-level option; everything else lives under `train`.
resume: null   # path of an unfinished run directory to continue from its latest checkpoint

train:
  # paper: 30,000 PPO iterations; on a CPU-only machine 100 (a small real run, minutes)
  max_iterations: ${by_device:${device},30000,100}
  runs_dir: runs              # run directories go to <runs_dir>/<name>/
  run_name: null              # null -> <encoder>-<map.tag>-<curriculum.name>-s<seed> (unique suffix if taken)
  if_exists: new              # run dir taken: new = unique -<k> suffix; skip_or_resume = skip finished, resume unfinished (sweeps, docs/sweeps.md)
  eval_interval: 50           # iterations between evaluations (paper: 50)
  # Env-side stage-10 evaluation (paper protocol): the target is called with cfg=, env=, device= and
  # returns a callable evaluator(policy=actor, iteration=it) -> {terrain: success rate in [0, 1]},
  # logged as metrics.csv eval_sr/<terrain>. null disables it.
  evaluator:
    _target_: deltaloco.envs.locomotion_env.Stage10Evaluator
  max_wall_s: null            # [s] stop after the iteration that ends past this budget (checkpointed; resume=<run dir>)
  print_every: 1              # progress line every this many iterations
  verbose: false              # true: also rsl-rl's model printout and warp's per-module load lines
  # torch.compile mode: null (eager), default, reduce-overhead, max-autotune (both replay CUDA graphs),
  # max-autotune-no-cudagraphs. Speed only: parameters and checkpoints are the same (docs/training.md).
  compile: null
  # what train.compile compiles: encoder (the terrain encoder) or model (the encoder and both MLP heads)
  compile_scope: encoder
  # torch.set_float32_matmul_precision: highest (full fp32), high (TF32 matmuls on GPUs that have it),
  # medium (bf16 internally). Changes numerics: part of the experiment, unlike train.compile.
  matmul_precision: highest
  # true: a new run starts its envs at random points of their first episode (spread time-outs); a
  # resumed run always does (LocomotionEnv.randomize_episode_phase). A training-time evaluation instead
  # restores the training env exactly (LocomotionEnv.save_state / load_state).
  init_at_random_ep_len: false
  # Handed to rsl-rl's OnPolicyRunner (deep-copied; rsl-rl pops keys).
  runner:
    num_steps_per_env: 24
    save_interval: 500        # checkpoint every this many iterations (and at the end)
    # rsl-rl's own NaN check after every env step syncs the host once per observation group, rewards and
    # dones (~4 syncs a rollout step); the env checks observations and rewards itself every
    # env.nan_check_interval steps on cuda (every step on the CPU) with one sync and names the term.
    check_for_nan: false
    obs_groups:
      actor: [policy]         # noisy observation
      critic: [critic]        # clean observation
    algorithm:
      class_name: deltaloco.rl.ppo:SmoothPPO
      smoothness_coef: 0.01   # weight of mean ||mu(o_t) - mu(o_t+1)||^2 (our choice; not given in the paper)
      share_encoder: true     # actor and critic share the encoder parameters (paper)
      # envs: mini-batches of whole env chunks; the smoothness term reuses PPO's actor pass (one encoder
      # pass fewer per mini-batch). samples: rsl-rl's shuffled transitions (runs made before this option).
      mini_batches: envs
      num_learning_epochs: 5
      num_mini_batches: 4
      clip_param: 0.2
      gamma: 0.99
      lam: 0.95
      value_loss_coef: 1.0
      entropy_coef: 0.005
      learning_rate: 1.0e-3
      max_grad_norm: 1.0
      optimizer: adam
      use_clipped_value_loss: true
      schedule: adaptive
      desired_kl: 0.01
      # upper bound of the adaptive rate (null: rsl-rl's 1e-2). docs/experiments.md "Which loss shapes the
      # shared encoder": one step at 1e-3 already moved a stage-1 policy by KL 0.86.
      max_learning_rate: null
      # Speed options with the same maths (docs/training.md "A fast training step"): mini-batches gathered
      # into buffers allocated once (envs mini-batches), and the actor's and critic's observations through
      # the shared encoder in one call. false: the per-field copies and two encoder calls of older runs.
      batch_buffers: true
      joint_encoder_pass: true
    actor:
      class_name: deltaloco.models.terrain_model:TerrainModel
      hidden_dims: [256, 128]
      activation: elu
      obs_normalization: true
      distribution_cfg:
        class_name: rsl_rl.modules:GaussianDistribution
        # 3.0: joint-target exploration of 0.3 rad at the paper's action scale 0.1 (1.0 explores 0.1 rad,
        # and its policies learned to dive, not to walk: docs/experiments.md "Exploration noise"). Our choice.
        init_std: 3.0
        std_type: scalar
      encoder_cfg: ${encoder}
      map_rows: ${map.rows}
      map_cols: ${map.cols}
      map_length_x: ${map.length_x}
      map_length_y: ${map.length_y}
    critic:
      class_name: deltaloco.models.terrain_model:TerrainModel
      hidden_dims: [512, 256, 128]
      activation: elu
      obs_normalization: true
      encoder_cfg: ${encoder}
      map_rows: ${map.rows}
      map_cols: ${map.cols}
      map_length_x: ${map.length_x}
      map_length_y: ${map.length_y}
