"""The training grid: layout, metadata, seeding, border, config selection errors."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from deltaloco.config import compose
from deltaloco.terrain import EVAL_ONLY_ELEMENTS, TileSpec, build_training_grid, load_generators, tile_rng


@pytest.fixture(scope="module")
def grid(small_grid_cfg):
    return build_training_grid(small_grid_cfg, seed=0)


def test_layout_and_metadata(grid, small_grid_cfg):
    names = [n for n, c in small_grid_cfg.grid.columns.items() if c > 0]
    per_type = {int(small_grid_cfg.grid.columns[n]) for n in names}
    (c,) = per_type
    assert c >= 3  # several independently seeded tiles per (type, stage)
    assert grid.type_names == tuple(names)
    T = len(names) * c * 2
    assert len(grid.tiles) == T
    for key in ("origin_xy", "size_xy", "spawn_xy", "field_lo", "field_hi"):
        assert getattr(grid.tiles, key).shape == (T, 2)
    for key in ("type_index", "stage", "spawn_yaw", "spawn_z"):
        assert getattr(grid.tiles, key).shape == (T,)
    assert grid.tiles.spawn_range.shape == (T, 3)
    assert set(grid.tiles.stage.tolist()) == {1, 10}
    assert sorted(set(grid.tiles.column.tolist())) == list(range(c))
    ny, nx = grid.heights.shape
    b = int(round(small_grid_cfg.grid.border / grid.resolution))
    # stage_columns: one column of 5 m tiles per stage along x, the types' c tiles of 1 m along y
    assert (ny, nx) == (len(names) * c * 50 + 2 * b, 2 * 250 + 2 * b)
    assert grid.heights.dtype == np.float32 and grid.steppable.dtype == bool
    assert grid.origin == pytest.approx((-small_grid_cfg.grid.border,) * 2)
    np.testing.assert_array_equal(grid.tiles.spawn_yaw, 0.0)
    np.testing.assert_array_equal(grid.tiles.spawn_z, 0.0)  # every tile spawns on its flat pad at level 0


def test_the_field_of_a_tile_is_its_stage_column(grid, small_grid_cfg):
    g = small_grid_cfg.grid
    t = grid.tiles
    for k in range(len(t)):
        lo, hi = t.field_lo[k], t.field_hi[k]
        # x: the tile plus the flat run-out behind its pad; y: every row of the grid, all at its stage
        assert lo[0] == pytest.approx(t.origin_xy[k, 0] - g.end_pad_length)
        assert hi[0] == pytest.approx(t.origin_xy[k, 0] + g.tile_length)
        assert (lo[1], hi[1]) == pytest.approx((0.0, len(t) // 2 * g.tile_width))
        same_x = t.origin_xy[:, 0] == t.origin_xy[k, 0]
        assert set(t.stage[same_x].tolist()) == {t.stage[k]}
    # each type's tiles of one stage sit side by side along y
    for name in grid.type_names:
        ys = sorted(t.origin_xy[(t.type_index == grid.type_names.index(name)) & (t.stage == 10), 1])
        assert np.allclose(np.diff(ys), g.tile_width)


def test_old_stage_rows_arrangement_is_unchanged_for_old_configs(small_grid_cfg):
    # a run made before the options: no arrangement, no spawn range, one tile per (type, stage)
    cfg = OmegaConf.to_container(small_grid_cfg, resolve=True)
    del cfg["grid"]["arrangement"], cfg["grid"]["spawn"]
    cfg["grid"]["columns"] = {k: min(1, v) for k, v in cfg["grid"]["columns"].items()}
    grid = build_training_grid(cfg, seed=0)
    names = [n for n, c in cfg["grid"]["columns"].items() if c > 0]
    b = int(round(cfg["grid"]["border"] / grid.resolution))
    assert grid.heights.shape == (2 * 50 + 2 * b, len(names) * 250 + 2 * b)
    np.testing.assert_array_equal(grid.tiles.spawn_range, 0.0)
    np.testing.assert_array_equal(grid.tiles.origin_xy[:, 0] / 5.0, np.tile(np.arange(len(names)), 2))
    with pytest.raises(ValueError, match="stage_columns, stage_rows"):
        build_training_grid({**cfg, "grid": {**cfg["grid"], "arrangement": "spiral"}}, seed=0)


def test_spawn_range_stays_on_the_pad_and_bad_values_are_named(grid, small_grid_cfg):
    g = small_grid_cfg.grid
    dx, dy, dyaw = grid.tiles.spawn_range[0]
    assert (dx, dy, dyaw) == pytest.approx((g.spawn.x, g.spawn.y_fraction * g.tile_width / 2, g.spawn.yaw))
    assert np.all(grid.tiles.spawn_xy[:, 0] - dx - grid.tiles.origin_xy[:, 0] >= 0.0)
    assert np.all(grid.tiles.spawn_xy[:, 0] + dx - grid.tiles.origin_xy[:, 0] <= g.pad_length)
    cfg = OmegaConf.to_container(small_grid_cfg, resolve=True)
    for key, value, match in (
        ("x", 0.6, "pad_length / 2"),
        ("y_fraction", 1.5, r"\[0, 1\]"),
        ("z", 1.0, "unknown"),
    ):
        bad = {**cfg, "grid": {**cfg["grid"], "spawn": {**cfg["grid"]["spawn"], key: value}}}
        with pytest.raises(ValueError, match=match):
            build_training_grid(bad, seed=0)


def test_held_out_seeds_are_refused_by_the_training_grid(small_grid_cfg):
    from deltaloco.terrain.catalog import HELDOUT_SEED_OFFSET

    with pytest.raises(ValueError, match="held-out"):
        build_training_grid(small_grid_cfg, seed=HELDOUT_SEED_OFFSET)


def test_tiles_sit_where_their_metadata_says(grid, small_grid_cfg):
    cfg = small_grid_cfg
    spec = TileSpec(
        length=cfg.grid.tile_length,
        width=cfg.grid.tile_width,
        resolution=cfg.resolution,
        pad_length=cfg.grid.pad_length,
        pit_depth=cfg.pit_depth,
    )
    gens = load_generators(cfg.generators)
    for name, column in (("stairs", 0), ("gaps", 2)):
        t = grid.tile_index(name, 10, column)
        assert grid.type_names[grid.tiles.type_index[t]] == name and grid.tiles.stage[t] == 10
        tile = gens[name](10, tile_rng(0, name, 10, column), spec=spec)
        j0, i0 = np.rint((grid.tiles.origin_xy[t] - np.array(grid.origin)) / grid.resolution).astype(int)
        ny, nx = tile.heights.shape
        # the tile as generated, except its flat run-out (the last end_pad_length metres, at its end level)
        keep = nx - int(round(cfg.grid.end_pad_length / cfg.resolution))
        block_h, block_s = (
            grid.heights[i0 : i0 + ny, j0 : j0 + nx],
            grid.steppable[i0 : i0 + ny, j0 : j0 + nx],
        )
        np.testing.assert_array_equal(block_h[:, :keep], tile.heights[:, :keep])
        np.testing.assert_array_equal(block_s[:, :keep], tile.steppable[:, :keep])
        assert np.all(block_h[:, keep:] == tile.end_height) and block_s[:, keep:].all()
        lo, hi = grid.tiles.origin_xy[t], grid.tiles.origin_xy[t] + grid.tiles.size_xy[t]
        assert np.all(grid.tiles.spawn_xy[t] > lo) and np.all(grid.tiles.spawn_xy[t] < hi)
        assert grid.tiles.size_xy[t, 0] - (grid.tiles.spawn_xy[t, 0] - lo[0]) >= 4.0  # 4 s at 1 m/s fit


def test_ground_behind_every_spawn_point_is_flat(small_grid_overrides):
    # full-size tiles: a robot stepping back from its spawn point stands on its own pad, then on the
    # previous tile's flat run-out -- never on that tile's pits (without the run-out, the stepping stones'
    # pits lie 0.5 m behind the grid stones' spawn point)
    cfg = compose([o for o in small_grid_overrides if not o.startswith("terrain.grid.tile_")]).terrain
    grid = build_training_grid(cfg, seed=0)
    behind = cfg.grid.pad_length / 2 + cfg.grid.end_pad_length  # flat length behind each spawn point [m]
    assert behind >= 0.9
    for t in range(len(grid.tiles)):
        sx, sy = grid.tiles.spawn_xy[t]
        j = lambda x: int(round((x - grid.origin[0]) / grid.resolution))  # noqa: E731
        i = lambda y: int(round((y - grid.origin[1]) / grid.resolution))  # noqa: E731
        rows = slice(i(sy - cfg.grid.tile_width / 2 + 0.02), i(sy + cfg.grid.tile_width / 2 - 0.02))
        strip = slice(j(sx - behind + 0.02), j(sx) + 1)
        assert np.all(grid.heights[rows, strip] == 0.0) and grid.steppable[rows, strip].all(), t
    # without it (runs made before the option) the tiles are exactly as generated, pits up to the edge
    raw = build_training_grid(OmegaConf.merge(cfg, {"grid": {"end_pad_length": 0.0}}), seed=0)
    assert (raw.heights < -0.5).sum() > (grid.heights < -0.5).sum()
    with pytest.raises(ValueError, match="end_pad_length"):
        build_training_grid(OmegaConf.merge(cfg, {"grid": {"end_pad_length": cfg.grid.tile_length}}), seed=0)


def test_lookup_table_matches_tile_index(grid):
    for t in range(len(grid.tiles)):
        assert grid.tile_lookup[grid.tiles.type_index[t], grid.tiles.stage[t], grid.tiles.column[t]] == t
    assert (grid.tile_lookup >= 0).sum() == len(grid.tiles)
    torch_tiles = grid.tiles.as_torch()
    assert torch_tiles["origin_xy"].shape == (len(grid.tiles), 2)


def test_several_tiles_per_type_and_stage_differ(grid):
    for name in grid.type_names:
        tiles = [grid.tile_index(name, 10, c) for c in range(grid.tile_lookup.shape[2])]
        blocks = set()
        for t in tiles:
            j0, i0 = np.rint((grid.tiles.origin_xy[t] - np.array(grid.origin)) / grid.resolution).astype(int)
            blocks.add(grid.heights[i0 : i0 + 50, j0 : j0 + 250].tobytes())
        assert len(blocks) == len(tiles), name  # stairs and slope too (their start_jitter)


def test_border_is_flat_steppable_ground(grid, small_grid_cfg):
    b = int(round(small_grid_cfg.grid.border / grid.resolution))
    for edge in (grid.heights[:b], grid.heights[-b:], grid.heights[:, :b], grid.heights[:, -b:]):
        assert np.all(edge == 0)
    assert grid.steppable[:b].all() and grid.steppable[:, -b:].all()


def test_same_seed_identical_other_seed_different(small_grid_cfg, grid):
    again = build_training_grid(small_grid_cfg, seed=0)
    assert np.array_equal(grid.heights, again.heights) and np.array_equal(grid.steppable, again.steppable)
    other = build_training_grid(small_grid_cfg, seed=1)
    assert not np.array_equal(grid.heights, other.heights)
    assert not grid.heights.flags.writeable


def test_training_grid_never_contains_eval_only_elements(grid):
    assert grid.elements().isdisjoint(EVAL_ONLY_ELEMENTS)
    assert not any(s.eval_only for s in grid.segments)
    assert {
        "stairs",
        "gaps",
        "stepping_stones",
        "grid_stones",
        "hills",
        "rough",
        "slope",
        "steps",
    } <= grid.elements()


def test_eval_only_generator_refused_in_grid(small_grid_cfg):
    cfg = OmegaConf.to_container(small_grid_cfg, resolve=True)
    cfg["generators"]["holes"] = cfg["eval_generators"]["terraced_holes"]
    cfg["grid"]["columns"]["holes"] = 1
    with pytest.raises(ValueError, match="evaluation-only"):
        build_training_grid(cfg, seed=0)
    cfg = OmegaConf.to_container(small_grid_cfg, resolve=True)
    cfg["grid"]["columns"]["terraced_holes"] = 1  # an eval generator is not a training type
    with pytest.raises(ValueError, match="grid_stones"):
        build_training_grid(cfg, seed=0)


def test_fine_variant_swaps_the_stones(small_grid_overrides):
    fine = compose(["terrain=fine", *small_grid_overrides]).terrain
    grid = build_training_grid(fine, seed=0)
    assert "fine_stepping_stones" in grid.type_names and "stepping_stones" not in grid.type_names
    assert len(grid.type_names) == 8
    assert fine.name == "fine"


def test_selection_errors_name_the_valid_types(grid, small_grid_cfg):
    with pytest.raises(ValueError) as err:
        grid.tile_index("lava", 3)
    for name in grid.type_names:
        assert name in str(err.value)
    with pytest.raises(ValueError, match=r"valid \(stage, column\)"):
        grid.tile_index("stairs", 5)  # the small grid has stages 1 and 10 only
    cfg = OmegaConf.to_container(small_grid_cfg, resolve=True)
    cfg["grid"]["columns"]["lava"] = 1
    with pytest.raises(ValueError) as err:
        build_training_grid(cfg, seed=0)
    for name in ("hills", "slope", "stairs", "steps", "rough", "gaps", "stepping_stones", "grid_stones"):
        assert name in str(err.value)


def test_bad_generator_parameters_are_named():
    cfg = compose().terrain
    bad = OmegaConf.to_container(cfg.generators, resolve=True)
    bad["stairs"]["riser"] = 0.1
    with pytest.raises(ValueError, match=r"unknown parameter.*riser.*accepts.*step_height"):
        load_generators(bad)
    bad = OmegaConf.to_container(cfg.generators, resolve=True)
    del bad["gaps"]["gap_width"]
    with pytest.raises(ValueError, match=r"missing parameter.*gap_width"):
        load_generators(bad)
    with pytest.raises(ValueError, match="_target_"):
        load_generators({"hills": {"amplitude": 0.1}})
