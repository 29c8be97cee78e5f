# The evaluation protocol (docs/evaluation.md): the `evaluate` node of conf/evaluate.yaml and
# conf/evaluate_figures.yaml, composed through their defaults lists; override as evaluate.<key>=<value>.
seeds: [0, 1, 2, 3, 4]     # the paper: 5 fixed evaluation seeds ...
episodes: 200              # ... x 200 episodes per terrain / course = 1,000 episodes
max_envs: 4096             # parallel envs per batch (more episodes run in several batches)
device: auto               # auto: cuda if available, else cpu
print_every: 100           # progress line every this many policy steps
run: [training, fine, courses, attention]   # suites run by default, in this order
# Terrain (docs/evaluation.md "Layouts and fields"): heldout = eval seed e's own layouts, terrain seed
# 1000000 + e (no training grid uses those seeds); training = the run's own training tiles, same fields.
layouts: heldout
layouts_per_seed: 2        # fields per (terrain, stage) and eval seed; the episodes are dealt over them
field:                     # each field: a training-size tile between mirror images of itself
  flank_fraction: 0.75     # mirrored strip on either side, of the tile's width (4 m tiles: 10 m fields)
  margin: 0.0              # [m] a base this far outside its field ends the episode as a failure
  spawn: {x: 0.2, y_fraction: 0.5, yaw: 0.0}   # spawn offsets on the pad: +-0.2 m, +-1 m, facing +x
# quick=true: a quick check, written to <run>/evals/quick/ (the tables never read it)
quick:
  seeds: [0]
  episodes: 8
  layouts_per_seed: 1

suites:
  training:                # stage-10 SR on each training terrain (Table I)
    _target_: deltaloco.evaluation.suites.TrainingSuite
    stage: 10
    distance: 3.2          # [m] body-forward travel in the 4.0 s episode
  fine:                    # standard and fine-grained stepping stones at stage 10 (Table II)
    _target_: deltaloco.evaluation.suites.FineSuite
    items: [stepping_stones, fine_stepping_stones]
    stage: 10
    distance: 3.2
  courses:                 # the four unseen mixed courses (Table IV)
    _target_: deltaloco.evaluation.suites.CourseSuite
    commands:              # v_x = 1.0 m/s (paper); no yaw-rate command on a 4 m wide strip (our choice)
      lin_vel_x: [1.0, 1.0]
      lin_vel_y: [0.0, 0.0]
      ang_vel_z: [0.0, 0.0]
  attention:               # GT steppable-surface ratio, FT attention ratio (Table V; DELTA only)
    _target_: deltaloco.evaluation.suites.AttentionSuite
    item: stepping_stones
    stage: 10
    distance: 3.2
    window_steps: 10       # 100 ms of policy steps before each touchdown
    field_start: 1.0       # [m] past the spawn pad before steps count (the 2 m map lies over the stones)

figures:
  out: results/figures
  attention:
    item: stepping_stones
    stage: 10
    step: 180              # policy step of the shown state (1.8 s: the base is over the stone field)
    touchdown_steps: 30    # future touchdowns within this many steps are marked
    seed: 0
  gallery:
    stages: [1, 5, 10]
