"""The preview writer produces one PNG per type/stage, per course, and the grid overview."""

import numpy as np
import pytest

from deltaloco.terrain.preview import render, write_previews

PNG = b"\x89PNG\r\n\x1a\n"


def test_render_one_tile(tmp_path):
    h = np.linspace(-1, 0.2, 60 * 80, dtype=np.float32).reshape(60, 80)
    path = render(tmp_path / "a" / "t.png", h, h > -0.5, resolution=0.02, title="t", clip_below=-0.3, dpi=30)
    assert path.read_bytes()[:8] == PNG


@pytest.mark.slow
def test_previews_written(small_grid_cfg, tmp_path):
    paths = write_previews(small_grid_cfg, tmp_path, seed=0, stages=(10,), dpi=30)
    names = {p.name for p in paths}
    n_types = len(small_grid_cfg.generators) + len(small_grid_cfg.eval_generators)
    assert len(paths) == n_types + len(small_grid_cfg.courses.layout) + 1
    assert {"stairs_stage10.png", "curved_gaps_stage10.png", "course_3.png", "training_grid.png"} <= names
    for p in paths:
        assert p.read_bytes()[:8] == PNG
