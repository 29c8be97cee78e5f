"""The terrain is simulated as heightfield blocks (scene.terrain_builder): same surface, no blow-ups."""

import numpy as np
import pytest
import torch

from deltaloco.sim.scene import terrain_blocks, terrain_height_at


def test_blocks_tile_the_grid_with_shared_seams():
    blocks = terrain_blocks((215, 331), 0.02, 1.0)  # 50 cells a side
    assert len(blocks) == 5 * 7
    rows = sorted({(r0, r1) for r0, r1, _, _ in blocks})
    cols = sorted({(c0, c1) for _, _, c0, c1 in blocks})
    assert rows[0][0] == 0 and rows[-1][1] == 214 and cols[0][0] == 0 and cols[-1][1] == 330
    # neighbours share their boundary sample: no gap, no overlap beyond it
    assert all(a[1] == b[0] for a, b in zip(rows, rows[1:]))
    assert all(a[1] == b[0] for a, b in zip(cols, cols[1:]))
    assert max(r1 - r0 for r0, r1 in rows) == 50 and max(c1 - c0 for c0, c1 in cols) == 50
    assert terrain_blocks((215, 331), 0.02, None) == [(0, 214, 0, 330)]
    with pytest.raises(ValueError, match="terrain_block must be null or >= 2 cells"):
        terrain_blocks((215, 331), 0.02, 0.01)


def test_spheres_rest_on_the_same_surface_across_block_seams():
    from deltaloco.sim.probe import settle_spheres

    res, origin = 0.02, (-1.0, -1.0)
    x = np.arange(101) * res + origin[0]
    # 0.6 m terraces 10 cm apart; 0.5 m blocks put seams at x, y = -0.5, 0, 0.5, inside the terraces
    heights = np.tile(0.1 * np.floor((x + 1.0 + 1e-6) / 0.6), (101, 1)).astype(np.float32)
    xy = np.array([[-0.5, -0.5], [0.0, 0.0], [0.5, 0.5], [0.0, -0.7], [-0.7, 0.3]])
    whole = settle_spheres(heights=heights, resolution=res, origin=origin, xy=xy, radius=0.03, duration=0.5)
    split = settle_spheres(
        heights=heights, resolution=res, origin=origin, xy=xy, radius=0.03, duration=0.5, terrain_block=0.5
    )
    want = terrain_height_at(heights, res, origin, xy) + 0.03
    assert np.abs(whole[:, 2] - want).max() < 0.002
    assert np.abs(split[:, 2] - whole[:, 2]).max() < 1e-3  # same resting height on and off seams
    assert np.abs(split[:, :2] - xy).max() < 0.01  # and no sideways push at a seam


@pytest.mark.slow
def test_blocks_remove_the_blow_ups_far_from_one_heightfields_centre():
    """Exploratory actions (0.3 rad joint-target noise) on the full training grid: with one 51 m x 43 m
    heightfield some robots are flung off by the solver (``implausible_state``); with 6 m blocks none."""
    from deltaloco.config import compose
    from deltaloco.envs import make_env

    # the 51 m x 43 m grid this was measured on: one tile per (type, stage), stage rows (runs before 2026-12-22)
    old_grid = ["terrain.grid.arrangement=stage_rows"]
    old_grid += [
        f"terrain.grid.columns.{t}={min(1, int(c))}" for t, c in compose().terrain.grid.columns.items()
    ]
    counts = {}
    for block in ("null", "6.0"):
        env = make_env(compose([f"env.solver.terrain_block={block}", *old_grid]), "cpu", num_envs=32)
        k = env.terminations.names.index("implausible_state")
        torch.manual_seed(0)
        n = 0
        with torch.inference_mode():
            for _ in range(150):
                env.step(3.0 * torch.randn(env.num_envs, 12))
                n += int(env.terminations.flags[k].sum())
        counts[block] = n
    assert counts["null"] > 0, counts  # the failure this guards against is real on this grid
    assert counts["6.0"] == 0, counts
