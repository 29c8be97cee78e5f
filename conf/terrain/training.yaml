# Terrain: the training grid (stage rows along y x terrain-type columns along x), the generator of every
# terrain type with its difficulty parameters, and the four mixed evaluation courses.
# A parameter written [a, b] takes value a at stage 1 and b at stage 10, linearly in between.
# Why these values: docs/terrain.md. Units: metres, radians.
name: standard
resolution: 0.02     # [m] grid spacing; the fine stones (radius 0.04 m) span 4 cells in diameter
# [m] gaps / space between stones lie this far below the local surface: a number, or a [stage 1, stage 10]
# pair (docs/terrain.md "Pits")
pit_depth: 1.0

grid:
  stages: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]   # one column of tiles per stage (along x)
  # stage_columns: a robot that walks off its tile sideways meets another tile of its stage; the rectangle
  # of its stage is its field (leaving it: the left_field failure). stage_rows: runs made before it.
  arrangement: stage_columns
  tile_length: 6.0   # [m] along x: 1 m pad + 4 s x 1.2 m/s + run-out
  tile_width: 4.0    # [m] along y
  pad_length: 1.0    # [m] flat spawn pad at the start of each tile
  end_pad_length: 0.5  # [m] flat run-out at the end of each tile: the ground right behind the next tile's pad
  border: 1.5        # [m] flat ground around the grid
  spawn:             # uniform spawn offsets from the pad's centre (docs/terrain.md "Spawn")
    x: 0.2           # [m] along the tile, +-
    y_fraction: 0.75 # across the tile, +- this fraction of its half-width (1.5 m of a 4 m tile)
    yaw: 0.5         # [rad] +- from facing +x
  columns:           # independently seeded tiles per (type, stage) (0 leaves the type out); type order
    hills: 3         # why 3: build time and memory in docs/terrain.md "Tiles per type and stage"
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
    amplitude: [0.02, 0.15]        # [m] largest |height|
    wavelength: [2.0, 1.5]         # [m] hill size
    taper: 0.5                     # [m] fade in/out at the tile ends
  slope:
    _target_: deltaloco.terrain.continuous.slope
    angle: [0.05, 0.40]            # [rad] (3 deg -> 23 deg)
    flights: [1, -1]               # up, then down
    flight_length: 2.0             # [m] horizontal length of each ramp
    landing_length: 0.5            # [m] flat top
    start_jitter: 0.3              # [m] the first ramp starts up to this much later (seeded per tile)
    grade_jitter: 0.05             # the tile's grade x U(0.95, 1.05)
  stairs:
    _target_: deltaloco.terrain.continuous.stairs
    step_height: [0.02, 0.17]      # [m] riser
    step_depth: [0.35, 0.28]       # [m] tread
    flights: [1, -1]               # up, then down
    flight_length: 2.0             # [m] per flight
    landing_length: 0.6            # [m]
    start_jitter: 0.3              # [m] the first flight starts up to this much later: its risers move
    height_jitter: 0.05            # the tile's riser height x U(0.95, 1.05)
  steps:
    _target_: deltaloco.terrain.continuous.steps
    block_size: [0.6, 0.4]         # [m] side of each random-height block
    max_height: [0.02, 0.12]       # [m] block heights uniform in [0, max]
  rough:
    _target_: deltaloco.terrain.continuous.rough
    amplitude: [0.005, 0.04]       # [m] largest |bump|
    wavelength: 0.15               # [m] bump size
    taper: 0.1                     # [m]
  gaps:
    _target_: deltaloco.terrain.discrete.gaps
    gap_width: [0.05, 0.25]        # [m] trench width along x
    platform_min: [1.0, 0.5]       # [m] platform length range
    platform_max: [1.4, 0.8]       # [m]
    height_variation: [0.0, 0.04]  # [m] platform level offsets
  stepping_stones:
    _target_: deltaloco.terrain.discrete.stepping_stones
    stone_radius: [0.20, 0.08]     # [m] round stones; 0.16 m across at stage 10
    stone_gap: [0.02, 0.14]        # [m] edge-to-edge; pitch 2 r + gap = 0.30 m at stage 10
    jitter: 0.5                    # centre jitter, fraction of gap / 2
    radius_variation: 0.0          # radius uniform in [(1 - v) r, r]
    height_variation: [0.0, 0.05]  # [m] stone top offsets
    grade: 0.0                     # [m/m] mean rise of the stone tops along x
  fine_stepping_stones:            # the fine-grained variant: half the standard stone radius
    _target_: deltaloco.terrain.discrete.stepping_stones
    stone_radius: [0.10, 0.04]     # [m] half of stepping_stones
    stone_gap: [0.02, 0.14]        # [m]
    jitter: 0.5
    radius_variation: 0.0
    height_variation: [0.0, 0.05]  # [m]
    grade: 0.0                     # [m/m]
  grid_stones:
    _target_: deltaloco.terrain.discrete.grid_stones
    stone_size: [0.45, 0.18]       # [m] square stone side
    stone_gap: [0.02, 0.12]        # [m] edge-to-edge
    height_variation: [0.0, 0.04]  # [m]
    alternate_height: 0.0          # [m] checkerboard offset (courses only)

eval_generators:                   # evaluation-only elements: allowed in courses, never in the grid
  terraced_holes:
    _target_: deltaloco.terrain.evaluation.terraced_holes
    terrace_height: 0.10           # [m] rise between terraces
    terrace_length: 1.5            # [m]
    hole_semi_major: [0.10, 0.22]  # [m] range
    hole_aspect: [0.4, 0.8]        # semi-minor / semi-major range
    hole_density: 0.9              # [1/m^2]
    irregularity: 0.25             # relative boundary wobble
    margin: 0.3                    # [m] hole centres keep off the segment ends
  curved_gaps:
    _target_: deltaloco.terrain.evaluation.curved_gaps
    gap_width: 0.18                # [m]
    platform_min: 0.8              # [m]
    platform_max: 1.1              # [m]
    curve_amplitude: 0.25          # [m] forward/back bend of each gap
    curve_wavelength: 2.5          # [m] bend period across y

courses:
  width: 4.0          # [m] across y
  start_length: 1.5   # [m] flat start pad (spawn in its middle)
  end_length: 2.0     # [m] flat pad after the finish line
  segment_pad: 0.5    # [m] flat landing at the start of every segment
  speed: 1.0          # [m/s] evaluation command v_x
  time_factor: 1.5    # time limit = distance / speed x factor
  border: 1.5         # [m]
  layout:             # segment: {type, stage, length [m], params: overrides of the generator's}
    course_1:         # gaps, irregular stepping stones, ascending stairs
      - {type: gaps, stage: 8, length: 6.0}
      - {type: stepping_stones, stage: 8, length: 6.0, params: {jitter: 1.0, radius_variation: 0.3}}
      - {type: stairs, stage: 8, length: 4.5, params: {flights: [1], flight_length: 3.0}}
      - {type: rough, stage: 1, length: 2.0}
    course_2:         # alternating grid stones, a downhill slope, descending stepping stones
      - {type: grid_stones, stage: 8, length: 6.0, params: {alternate_height: 0.06}}
      - {type: slope, stage: 7, length: 4.0, params: {flights: [-1], flight_length: 3.0}}
      - {type: stepping_stones, stage: 8, length: 6.0, params: {grade: -0.06}}
      - {type: rough, stage: 1, length: 2.0}
    course_3:         # hills, rough tiles, stairs, terraced platforms with irregular elliptical holes
      - {type: hills, stage: 8, length: 4.0}
      - {type: rough, stage: 8, length: 3.0}
      - {type: stairs, stage: 8, length: 3.5, params: {flights: [1], flight_length: 2.5}}
      - {type: terraced_holes, stage: 8, length: 6.5}
      - {type: stairs, stage: 8, length: 3.5, params: {flights: [-1], flight_length: 2.5}}
    course_4:         # rough ground, stairs, elevated platforms with curved gaps
      - {type: rough, stage: 8, length: 4.0}
      - {type: stairs, stage: 8, length: 3.5, params: {flights: [1], flight_length: 2.5}}
      - {type: curved_gaps, stage: 8, length: 7.0}
      - {type: stairs, stage: 8, length: 3.5, params: {flights: [-1], flight_length: 2.5}}
      - {type: rough, stage: 1, length: 2.0}
