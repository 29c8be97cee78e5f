# python -m deltaloco.play run=<run dir | checkpoint> [key=value ...] (docs/export.md): an MP4 and a PNG
# contact sheet of the actor on one training tile (type + stage) or one evaluation course.
# set.<key>=<value> overrides the run's stored config for the env only (set.terrain=fine swaps the group;
# the policy always uses the stored config), e.g. set.env.eval_commands.ang_vel_z=[0.0,0.0].
run: ???            # run directory (its latest checkpoint) or <run>/checkpoints/model_<it>.pt
type: null          # training terrain type (null: the grid's first)
stage: null         # stage of the tile (null: the grid's highest)
course: null        # an evaluation course instead, e.g. course_1 (not with type/stage)
seconds: 8.0        # [s] length of the video
fps: 50             # frames per second, a divisor of the 100 Hz policy rate
num_envs: 1         # envs to run and draw, 1..4 (one panel row each)
out: null           # output folder (null: <run dir>/videos)
overlay: false      # draw the encoder's sampling points / attention
clean_obs: false    # feed the noise-free (critic) observation
width: 960          # [px] frame width
verbose: false      # also print warp's module-load lines
set: {}             # overrides of the run's config for the env
