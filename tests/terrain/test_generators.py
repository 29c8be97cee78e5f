"""Each generator's stage-10 tile has the configured dimensions, measured from the arrays."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from deltaloco.terrain import MAX_STAGE, at_stage, tile_rng

TYPES = [
    "hills",
    "slope",
    "stairs",
    "steps",
    "rough",
    "gaps",
    "stepping_stones",
    "fine_stepping_stones",
    "grid_stones",
]
DISCRETE = ["gaps", "stepping_stones", "fine_stepping_stones", "grid_stones"]


def make(generators, spec, name, stage, seed=0):
    return generators[name](stage, tile_rng(seed, name, stage, 0), spec=spec)


def param(cfg, name, key, stage=MAX_STAGE):
    return at_stage(cfg.generators[name][key], stage)


def runs(row: np.ndarray, value: bool) -> np.ndarray:
    """Lengths (in cells) of the maximal runs of ``value`` in a 1-D bool array, excluding runs touching the ends."""
    padded = np.concatenate([[0], (row == value).astype(np.int8), [0]])
    edges = np.flatnonzero(np.diff(padded))
    starts, ends = edges[::2], edges[1::2]
    keep = (starts > 0) & (ends < row.size)
    return (ends - starts)[keep]


def body(tile, spec):
    """The part of the tile after the spawn pad."""
    return tile.heights[:, int(round(spec.pad_length / spec.resolution)) :], tile.steppable[
        :, int(round(spec.pad_length / spec.resolution)) :
    ]


@pytest.mark.parametrize("name", TYPES)
def test_tile_shape_pad_and_spawn(generators, spec, name):
    tile = make(generators, spec, name, MAX_STAGE)
    assert tile.heights.shape == spec.shape == (200, 300)
    assert tile.heights.dtype == np.float32 and tile.steppable.dtype == bool
    assert tile.size[0] >= 5.0  # 4 s at 1 m/s plus the pad
    pad = slice(0, int(round(spec.pad_length / spec.resolution)))
    assert np.all(tile.heights[:, pad] == 0) and tile.steppable[:, pad].all()
    x, y = tile.spawn_xy
    assert 0 < x < spec.pad_length and 0 < y < spec.width and tile.spawn_yaw == 0.0
    assert not tile.heights.flags.writeable  # tiles are immutable
    assert np.isfinite(tile.heights).all()


def test_stairs_stage10(generators, spec, terrain_cfg):
    tile = make(generators, spec, "stairs", MAX_STAGE)
    h_step = param(terrain_cfg, "stairs", "step_height")
    depth = param(terrain_cfg, "stairs", "step_depth")
    row = tile.heights[spec.shape[0] // 2].astype(np.float64)
    assert np.all(tile.heights == row[None, :])
    d = np.diff(row)
    risers = np.flatnonzero(np.abs(d) > 1e-6)
    j = terrain_cfg.generators.stairs.height_jitter  # one riser height per tile, within +-j of the stage's
    np.testing.assert_allclose(np.abs(d[risers]), np.abs(d[risers[0]]), atol=1e-5)
    assert abs(abs(d[risers[0]]) / h_step - 1.0) <= j + 1e-6
    ups, downs = risers[d[risers] > 0], risers[d[risers] < 0]
    assert len(ups) == len(downs) == int(np.floor(terrain_cfg.generators.stairs.flight_length / depth))
    treads = np.concatenate([np.diff(ups), np.diff(downs)]) * spec.resolution
    np.testing.assert_allclose(treads, depth, atol=spec.resolution)
    assert row[-1] == pytest.approx(0.0, abs=1e-6)  # up then down: back to level 0


def test_slope_stage10(generators, spec, terrain_cfg):
    tile = make(generators, spec, "slope", MAX_STAGE)
    angle = param(terrain_cfg, "slope", "angle")
    g = np.diff(tile.heights[0].astype(np.float64)) / spec.resolution
    ramp = np.abs(g) > 1e-3
    j = terrain_cfg.generators.slope.grade_jitter  # one grade per tile, within +-j of the stage's
    np.testing.assert_allclose(np.abs(g[ramp]), np.abs(g[ramp][0]), rtol=1e-3)
    assert abs(np.abs(g[ramp][0]) / np.tan(angle) - 1.0) <= j + 1e-3
    assert (g[ramp] > 0).any() and (g[ramp] < 0).any()


@pytest.mark.parametrize("name", ["stairs", "slope"])
def test_stairs_and_slope_vary_with_the_seed_unless_their_jitters_are_zero(
    generators, spec, terrain_cfg, name
):
    from deltaloco.terrain import load_generators

    tiles = [generators[name](MAX_STAGE, np.random.default_rng(s), spec=spec).heights for s in range(4)]
    assert len({t.tobytes() for t in tiles}) == 4
    cfg = OmegaConf.to_container(terrain_cfg.generators, resolve=True)
    for key in ("start_jitter", "height_jitter", "grade_jitter"):
        cfg[name].pop(key, None)  # a config made before the jitters
    old = load_generators(cfg)[name]
    tiles = [old(MAX_STAGE, np.random.default_rng(s), spec=spec).heights for s in range(4)]
    assert len({t.tobytes() for t in tiles}) == 1
    cfg[name]["start_jitter"] = cfg[name]["landing_length"] + 0.1
    with pytest.raises(ValueError, match="start_jitter"):
        load_generators(cfg)[name](MAX_STAGE, np.random.default_rng(0), spec=spec)


@pytest.mark.parametrize("name", ["hills", "rough"])
def test_hills_and_rough_amplitude(generators, spec, terrain_cfg, name):
    tile = make(generators, spec, name, MAX_STAGE)
    assert np.abs(tile.heights).max() == pytest.approx(param(terrain_cfg, name, "amplitude"), rel=1e-5)
    assert tile.steppable.all()


def test_hills_are_smooth_not_rough(generators, spec):
    # hills vary over metres, rough ground over centimetres: compare the cell-to-cell change per amplitude
    hills, rough = (make(generators, spec, n, MAX_STAGE).heights for n in ("hills", "rough"))
    hill_step = np.abs(np.diff(hills, axis=1)).max() / np.abs(hills).max()
    rough_step = np.abs(np.diff(rough, axis=1)).max() / np.abs(rough).max()
    assert hill_step < 0.1 < rough_step


def test_steps_stage10(generators, spec, terrain_cfg):
    tile = make(generators, spec, "steps", MAX_STAGE)
    h, _ = body(tile, spec)
    top = param(terrain_cfg, "steps", "max_height")
    assert h.min() >= 0 and h.max() <= top
    assert h.max() - h.min() > 0.9 * top
    size = param(terrain_cfg, "steps", "block_size")
    row = h[spec.shape[0] // 2].astype(np.float64)
    changes = np.flatnonzero(np.abs(np.diff(row)) > 0)
    np.testing.assert_allclose(np.diff(changes) * spec.resolution, size, atol=spec.resolution)


def test_gaps_stage10(generators, spec, terrain_cfg):
    tile = make(generators, spec, "gaps", MAX_STAGE)
    h, s = body(tile, spec)
    width = param(terrain_cfg, "gaps", "gap_width")
    gap_runs = runs(s[0], False) * spec.resolution
    assert len(gap_runs) >= 4
    np.testing.assert_allclose(gap_runs, width, atol=spec.resolution)
    plat = runs(s[0], True) * spec.resolution
    lo, hi = param(terrain_cfg, "gaps", "platform_min"), param(terrain_cfg, "gaps", "platform_max")
    assert plat.min() >= lo - spec.resolution and plat.max() <= hi + spec.resolution
    var = param(terrain_cfg, "gaps", "height_variation")
    assert np.all(h[~s] <= -spec.pit_depth_at(MAX_STAGE) + var) and np.all(np.abs(h[s]) <= var)


@pytest.mark.parametrize("name", ["stepping_stones", "fine_stepping_stones"])
def test_stepping_stones_stage10(generators, spec, terrain_cfg, name):
    tile = make(generators, spec, name, MAX_STAGE)
    h, s = body(tile, spec)
    r = param(terrain_cfg, name, "stone_radius")
    gap = param(terrain_cfg, name, "stone_gap")
    # the longest chord of a disc is its diameter; many stones guarantee a row near some centre
    chords = np.concatenate([runs(row, True) for row in s])
    assert chords.max() * spec.resolution == pytest.approx(2 * r, abs=1.01 * spec.resolution)
    # jitter moves stones but keeps their area: the steppable share is pi r^2 / pitch^2
    assert s.mean() == pytest.approx(np.pi * r**2 / (2 * r + gap) ** 2, rel=0.12)
    # neighbouring stones never merge: every pit run along a row is at least the unjittered share of the gap
    jitter = param(terrain_cfg, name, "jitter")
    assert (
        np.concatenate([runs(row, False) for row in s]).min() * spec.resolution
        >= (1 - jitter) * gap - 2 * spec.resolution
    )


def test_fine_stones_have_half_the_radius(terrain_cfg):
    for stage in (1, MAX_STAGE):
        std = param(terrain_cfg, "stepping_stones", "stone_radius", stage)
        fine = param(terrain_cfg, "fine_stepping_stones", "stone_radius", stage)
        assert fine == pytest.approx(0.5 * std)
    std_cfg, fine_cfg = terrain_cfg.generators.stepping_stones, terrain_cfg.generators.fine_stepping_stones
    assert std_cfg._target_ == fine_cfg._target_  # same generator, another config
    assert {k: v for k, v in std_cfg.items() if k != "stone_radius"} == {
        k: v for k, v in fine_cfg.items() if k != "stone_radius"
    }


def test_grid_stones_stage10(generators, spec, terrain_cfg):
    tile = make(generators, spec, "grid_stones", MAX_STAGE)
    _, s = body(tile, spec)
    size = param(terrain_cfg, "grid_stones", "stone_size")
    gap = param(terrain_cfg, "grid_stones", "stone_gap")
    row = s[np.argmax(s.sum(1))]  # a row through a line of stones
    np.testing.assert_allclose(runs(row, True) * spec.resolution, size, atol=spec.resolution)
    np.testing.assert_allclose(runs(row, False) * spec.resolution, gap, atol=spec.resolution)
    col = s[:, np.argmax(s.sum(0))]
    np.testing.assert_allclose(runs(col, True) * spec.resolution, size, atol=spec.resolution)


@pytest.mark.parametrize("name", DISCRETE)
def test_mask_marks_tops_steppable_and_pits_not(generators, spec, terrain_cfg, name):
    for stage in (1, MAX_STAGE):
        tile = make(generators, spec, name, stage)
        deep = tile.heights < -0.5 * spec.pit_depth_at(stage)
        assert np.array_equal(tile.steppable, ~deep)
        assert deep.any()


def measure(name, tile, spec):
    h, s = body(tile, spec)
    row = h[h.shape[0] // 2].astype(np.float64)
    return {
        "hills": lambda: np.abs(h).max(),
        "rough": lambda: np.abs(h).max(),
        "slope": lambda: np.abs(np.diff(row)).max(),
        "stairs": lambda: np.abs(np.diff(row)).max(),
        "steps": lambda: float(h.max() - h.min()),
        "gaps": lambda: runs(s[0], False).mean(),
        # sparser footholds are harder: the steppable share falls with the stage
        "stepping_stones": lambda: -s.mean(),
        "fine_stepping_stones": lambda: -s.mean(),
        "grid_stones": lambda: -s.mean(),
    }[name]()


@pytest.mark.parametrize("name", TYPES)
def test_difficulty_is_monotone_in_stage(generators, spec, name):
    values = [measure(name, make(generators, spec, name, stage), spec) for stage in range(1, MAX_STAGE + 1)]
    assert np.all(np.diff(values) >= 0), values
    assert values[-1] > values[0]


@pytest.mark.parametrize("name", TYPES)
def test_seeded(generators, spec, name):
    a, b, c = (make(generators, spec, name, 7, seed) for seed in (3, 3, 4))
    assert np.array_equal(a.heights, b.heights) and np.array_equal(a.steppable, b.steppable)
    if name not in ("slope", "stairs"):  # these two are deterministic shapes
        assert not np.array_equal(a.heights, c.heights)


def test_stage_values_interpolate_linearly():
    assert at_stage([1.0, 10.0], 1) == 1.0 and at_stage([1.0, 10.0], 10) == 10.0
    assert at_stage([1.0, 10.0], 4) == pytest.approx(4.0)
    assert at_stage(0.3, 7) == 0.3
    with pytest.raises(ValueError, match="1..10"):
        at_stage([0, 1], 11)
    with pytest.raises(ValueError, match="pair"):
        at_stage([0, 1, 2], 3)


@pytest.mark.parametrize("name", DISCRETE)
def test_pit_depth_pair_runs_over_the_stages(generators, spec, name):
    # pits lie exactly pit_depth_at(stage) below the stone / platform tops (no height variation at stage 1)
    from dataclasses import replace

    staged = replace(spec, pit_depth=[0.05, 1.0])
    depths = [staged.pit_depth_at(stage) for stage in range(1, MAX_STAGE + 1)]
    assert (
        np.all(np.diff(depths) > 0) and depths[0] == pytest.approx(0.05) and depths[-1] == pytest.approx(1.0)
    )
    h, s = body(make(generators, staged, name, 1), staged)
    np.testing.assert_allclose(h[~s], -0.05, atol=1e-6)
    h10, s10 = body(make(generators, staged, name, MAX_STAGE), staged)
    assert h10[~s10].max() < -0.9


def test_pit_depth_must_be_positive_number_or_pair(spec):
    from dataclasses import replace

    for bad in (0.0, -1.0, [0.05, 0.0], [0.1, 0.5, 1.0]):
        with pytest.raises(ValueError, match="pit_depth"):
            replace(spec, pit_depth=bad)
    assert replace(spec, pit_depth=0.3).pit_depth_at(7) == pytest.approx(0.3)
