"""The four mixed evaluation courses."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from deltaloco.terrain import EVAL_ONLY_ELEMENTS, at_stage, build_courses

EXPECTED = {
    "course_1": {"gaps", "stepping_stones", "stairs"},
    "course_2": {"grid_stones", "slope", "stepping_stones"},
    "course_3": {"hills", "rough", "stairs", "terraced_platforms", "elliptical_holes"},
    "course_4": {"rough", "stairs", "elevated_platforms", "curved_gaps"},
}


@pytest.fixture(scope="module")
def courses(terrain_cfg):
    return build_courses(terrain_cfg, seed=0)


def test_courses_contain_their_elements(courses):
    assert courses.type_names == tuple(EXPECTED)
    for k, name in enumerate(courses.type_names):
        have = {e for s in courses.segments if s.tile == k for e in s.elements}
        assert EXPECTED[name] <= have, name
    eval_only = {e for s in courses.segments if s.eval_only for e in s.elements} & EVAL_ONLY_ELEMENTS
    assert {"elliptical_holes", "curved_gaps"} <= eval_only


def test_lengths_finish_and_time_limit(courses, terrain_cfg):
    cc = terrain_cfg.courses
    t = courses.tiles
    length = t.finish_x - t.spawn_xy[:, 0]
    assert np.all(length >= 18.0) and np.all(t.size_xy[:, 0] <= 30.0)
    np.testing.assert_allclose(t.time_limit, length / cc.speed * cc.time_factor)
    np.testing.assert_array_equal(t.spawn_yaw, 0.0)
    for k in range(len(t)):
        segs = [s for s in courses.segments if s.tile == k]
        assert segs[0].x_start == pytest.approx(cc.start_length)
        assert segs[-1].x_end == pytest.approx(t.finish_x[k])
        assert all(a.x_end == pytest.approx(b.x_start) for a, b in zip(segs, segs[1:]))


def rows_of(courses, k):
    ny = int(round(courses.tiles.size_xy[k, 1] / courses.resolution))
    b = int(round(-courses.origin[1] / courses.resolution))
    return slice(b + k * ny, b + (k + 1) * ny)


def cols_between(courses, x0, x1):
    j = lambda x: int(round((x - courses.origin[0]) / courses.resolution))  # noqa: E731
    return slice(j(x0), j(x1))


def test_holes_and_gaps_are_deep_and_not_steppable(courses, terrain_cfg):
    for seg in courses.segments:
        if seg.type_name not in ("terraced_holes", "curved_gaps", "gaps", "stepping_stones", "grid_stones"):
            continue
        r, c = rows_of(courses, seg.tile), cols_between(courses, seg.x_start, seg.x_end)
        h, s = courses.heights[r, c], courses.steppable[r, c]
        assert (~s).any(), seg.type_name
        depth = at_stage(terrain_cfg.pit_depth, seg.stage)
        assert h[~s].max() <= h[s].min() - 0.5 * depth, seg.type_name


def test_joins_are_continuous(courses):
    # the nominal level carries over: the flat pad that starts a segment sits where the previous one ended
    for seg in courses.segments:
        r = rows_of(courses, seg.tile)
        j = int(round((seg.x_start - courses.origin[0]) / courses.resolution))
        # compare walkable surfaces only: a segment may end in the pit between its last stones
        before = courses.heights[r, j - 15 : j][courses.steppable[r, j - 15 : j]]
        after = courses.heights[r, j]
        assert before.size > 0, seg.type_name
        assert np.abs(np.median(before) - np.median(after)) <= 0.1, seg.type_name
    finish = courses.tiles.finish_x
    for k in range(len(courses.tiles)):
        r = rows_of(courses, k)
        end = courses.heights[r, cols_between(courses, finish[k], finish[k] + 1.5)]
        assert np.ptp(end) == 0  # flat run-out after the finish line


def test_seeded(terrain_cfg, courses):
    again = build_courses(terrain_cfg, seed=0)
    assert np.array_equal(courses.heights, again.heights)
    assert not np.array_equal(courses.heights, build_courses(terrain_cfg, seed=5).heights)


def test_unknown_segment_type_names_valid_ones(terrain_cfg):
    cfg = OmegaConf.to_container(terrain_cfg, resolve=True)
    cfg["courses"]["layout"]["course_1"][0]["type"] = "lava"
    with pytest.raises(ValueError) as err:
        build_courses(cfg, seed=0)
    for name in ("gaps", "stairs", "terraced_holes", "curved_gaps"):
        assert name in str(err.value)
    cfg = OmegaConf.to_container(terrain_cfg, resolve=True)
    cfg["courses"]["layout"]["course_1"][0]["params"] = {"width": 0.3}
    with pytest.raises(ValueError, match="gap_width"):
        build_courses(cfg, seed=0)
