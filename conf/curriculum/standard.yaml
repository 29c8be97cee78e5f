# Per-env stage curriculum (docs/training.md "Curriculum"). The env instantiates it with
# num_envs, terrain_types and device. Pair with terrain=training (the default terrain set).
_target_: deltaloco.curriculum.StageCurriculum
name: standard
num_stages: 10
initial_stage: 1
promote_after: 2          # consecutive successes
demote_after: 3           # consecutive failures
top_reset_prob: 0.2       # on promotion past stage 10: back to stage 1 with this probability...
top_resample_range: [6, 10]  # ...else uniform over these stages (inclusive)
success_ratio: 0.8        # |displacement_xy| >= ratio * |v_cmd_xy| * t_episode
fail_on_termination: true
sampler:
  _target_: deltaloco.curriculum.AdaptiveTerrainSampler
  _partial_: true
  ema_alpha: 0.02         # per finished episode of that type
  temperature: 0.25
  min_prob: 0.02          # floor per terrain type (<= 1/K)
  success_weight: 0.5
  stage_weight: 0.5
  initial_success: 0.0
