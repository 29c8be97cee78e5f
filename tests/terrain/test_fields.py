"""Evaluation fields: a training-size tile between its mirror images, the layouts they hold, their metadata."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from deltaloco.terrain import build_training_grid
from deltaloco.terrain.catalog import HELDOUT_SEED_OFFSET
from deltaloco.terrain.fields import build_eval_fields, mirror_flanks, seed_independent

FLANK = 1.0  # [m] on the 1 m wide tiles of the small grid


def _centre(fields, t, cfg):
    """``(heights, steppable)`` of field ``t``'s own tile (without its mirrored flanks)."""
    res, g = fields.resolution, cfg.grid
    j0, i0 = np.rint((fields.tiles.origin_xy[t] - np.array(fields.origin)) / res).astype(int)
    i0 += int(round(FLANK / res))
    ny, nx = int(round(g.tile_width / res)), int(round(g.tile_length / res))
    return fields.heights[i0 : i0 + ny, j0 : j0 + nx], fields.steppable[i0 : i0 + ny, j0 : j0 + nx]


def _tile(grid, t):
    res = grid.resolution
    j0, i0 = np.rint((grid.tiles.origin_xy[t] - np.array(grid.origin)) / res).astype(int)
    nx, ny = np.rint(grid.tiles.size_xy[t] / res).astype(int)
    return grid.heights[i0 : i0 + ny, j0 : j0 + nx], grid.steppable[i0 : i0 + ny, j0 : j0 + nx]


def test_mirror_flanks_continue_the_surface():
    a = np.arange(12.0).reshape(4, 3)
    m = mirror_flanks(a, 2)
    assert m.shape == (8, 3)
    np.testing.assert_array_equal(m[2:6], a)
    np.testing.assert_array_equal(m[:2], a[:2][::-1])  # row 1, row 0 | row 0, row 1, ...
    np.testing.assert_array_equal(m[6:], a[2:][::-1])
    with pytest.raises(ValueError, match="within"):
        mirror_flanks(a, 5)


def test_training_layouts_are_the_training_tiles_and_held_out_ones_never_are(small_grid_cfg):
    seed = 3
    grid = build_training_grid(small_grid_cfg, seed=seed)
    columns = int(small_grid_cfg.grid.columns.hills)
    names = list(small_grid_cfg.generators)  # every terrain type, trained or not (fine stones)
    own = {(n, 10): [(seed, c) for c in range(columns)] for n in grid.type_names}
    held = {(n, 10): [(HELDOUT_SEED_OFFSET + e, k) for e in (0, 1) for k in range(2)] for n in names}
    own_fields = build_eval_fields(small_grid_cfg, layouts=own, flank=FLANK)
    held_fields = build_eval_fields(small_grid_cfg, layouts=held, flank=FLANK)
    for name in grid.type_names:
        for c in range(columns):
            h, s = _centre(own_fields, own_fields.tile_index(name, 10, c), small_grid_cfg)
            th, ts = _tile(grid, grid.tile_index(name, 10, c))
            np.testing.assert_array_equal(h, th)
            np.testing.assert_array_equal(s, ts)
    for name in names:
        train = (
            [_tile(grid, grid.tile_index(name, 10, c)) for c in range(columns)]
            if name in grid.type_names
            else []
        )
        train.append(
            _centre(
                build_eval_fields(small_grid_cfg, layouts={(name, 10): [(seed, 0)]}, flank=FLANK),
                0,
                small_grid_cfg,
            )
        )
        for j in range(4):
            h, s = _centre(held_fields, held_fields.tile_index(name, 10, j), small_grid_cfg)
            assert not any(np.array_equal(h, th) for th, _ in train), (name, j)
    assert seed_independent(small_grid_cfg, list(held)) == []


def test_a_config_without_jitters_makes_stairs_and_slope_seed_independent(small_grid_cfg):
    cfg = OmegaConf.to_container(small_grid_cfg, resolve=True)
    for name, scale in (("stairs", "height_jitter"), ("slope", "grade_jitter")):
        del cfg["generators"][name]["start_jitter"], cfg["generators"][name][scale]  # as in runs made before
    items = [("stairs", 10), ("slope", 10), ("hills", 10)]
    assert seed_independent(cfg, items) == [("stairs", 10), ("slope", 10)]


def test_field_geometry_and_metadata(small_grid_cfg):
    g = small_grid_cfg.grid
    layouts = {
        ("gaps", 10): [(HELDOUT_SEED_OFFSET, 0), (HELDOUT_SEED_OFFSET, 1)],
        ("hills", 5): [(7, 0), (7, 1)],
    }
    spawn = {"x": 0.1, "y_fraction": 0.5, "yaw": 0.0}
    f = build_eval_fields(small_grid_cfg, layouts=layouts, flank=FLANK, spawn=spawn)
    assert f.type_names == ("gaps", "hills") and len(f.tiles) == 4
    width = g.tile_width + 2 * FLANK
    np.testing.assert_allclose(f.tiles.size_xy, [[g.tile_length, width]] * 4)
    np.testing.assert_allclose(
        f.tiles.field_hi - f.tiles.field_lo, [[g.tile_length + g.end_pad_length, width]] * 4
    )
    # spawn in the middle of the tile's pad, which is the middle of the field
    np.testing.assert_allclose(f.tiles.spawn_xy - f.tiles.origin_xy, [[g.pad_length / 2, width / 2]] * 4)
    np.testing.assert_allclose(f.tiles.spawn_range, [[0.1, 0.5 * g.tile_width / 2, 0.0]] * 4)
    assert f.tile_index("hills", 5, 1) == 3 and f.tiles.stage.tolist() == [10, 10, 5, 5]
    # the whole pad, flanks included, is flat and steppable; gaps cross the whole field
    i0 = int(round((f.tiles.origin_xy[0, 1] - f.origin[1]) / f.resolution))
    rows = slice(i0, i0 + int(round(width / f.resolution)))
    j0 = int(round(-f.origin[0] / f.resolution))
    pad = f.heights[rows, j0 : j0 + int(round(g.pad_length / f.resolution))]
    assert np.all(pad == 0.0)
    gap_cols = ~f.steppable[rows, j0 : j0 + int(round(g.tile_length / f.resolution))]
    assert np.array_equal(gap_cols.all(axis=0), gap_cols.any(axis=0))  # trenches run across the field
    with pytest.raises(ValueError, match="flank"):
        build_eval_fields(small_grid_cfg, layouts=layouts, flank=g.tile_width + 1.0)
    with pytest.raises(ValueError, match="lava"):
        build_eval_fields(small_grid_cfg, layouts={("lava", 10): [(0, 0)]}, flank=FLANK)
    with pytest.raises(ValueError, match="same number"):
        build_eval_fields(small_grid_cfg, layouts={("gaps", 10): [(0, 0)], ("hills", 10): []}, flank=FLANK)
