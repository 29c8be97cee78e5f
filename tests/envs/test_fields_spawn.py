"""Spawn-pose randomisation, the choice among a (type, stage)'s tiles, and the left_field failure."""

from types import SimpleNamespace

import pytest
import torch
from env_helpers import small_env

from deltaloco.envs import terminations

N = 16


def test_left_field_is_the_base_outside_its_tiles_rectangle():
    s = SimpleNamespace(
        base_pos_w=torch.tensor([[1.0, 1.0, 0.4], [-0.1, 1.0, 0.4], [1.0, 4.05, 0.4], [2.9, 0.2, 0.4]]),
        tile_index=torch.tensor([0, 0, 0, 1]),
        tile_field_lo=torch.tensor([[0.0, 0.0], [3.0, 0.0]]),
        tile_field_hi=torch.tensor([[6.0, 4.0], [9.0, 4.0]]),
    )
    assert terminations.left_field(s).tolist() == [False, True, True, True]
    assert terminations.left_field(s, margin=0.2).tolist() == [False, False, False, False]


@pytest.fixture(scope="module")
def env():
    return small_env(N, "env.episode_length_s=0.05")


def test_resets_draw_the_spawn_pose_and_every_tile_of_the_type_and_stage(env):
    from deltaloco.maps import yaw_from_quat

    xy, yaw, tiles = [], [], []
    for _ in range(6):  # 5-step episodes: every step 5 all envs reset
        for _ in range(5):
            env.step(torch.zeros(N, 12))
        t = env.tile_index.clone()
        tiles.append(t)
        xy.append(env.start_pos_w[:, :2] - env.tile_spawn_xy[t])
        yaw.append(yaw_from_quat(env.base_quat_w) - env.tile_spawn_yaw[t])
    xy, yaw, tiles = torch.cat(xy), torch.cat(yaw), torch.cat(tiles)
    r = env.tile_spawn_range[tiles]
    assert (xy.abs() <= r[:, :2] + 1e-4).all() and (yaw.abs() <= r[:, 2] + 0.05).all()
    assert xy[:, 1].std() > 0.2 * r[0, 1] and yaw.std() > 0.2 * r[0, 2]  # really drawn, not fixed
    cols = torch.as_tensor(env.terrain_map.tiles.column)[tiles]
    assert set(cols.tolist()) == set(range(env.tile_lookup.shape[2]))


def test_leaving_the_field_ends_the_episode_as_a_failure(env):
    env.step(torch.zeros(N, 12))
    snap = env.sim.snapshot()
    t = int(env.tile_index[0])
    # env 0 put down past the far end of its field (on the next stage's pad, flat ground)
    snap["root_pos"][0, 0] = env.tile_field_hi[t, 0] + 0.3
    env.sim.reset(torch.tensor([True] + [False] * (N - 1)), **snap)
    _, _, done, extras = env.step(torch.zeros(N, 12))
    k = env.terminations.names.index("left_field")
    assert bool(env.terminations.flags[k, 0]) and bool(done[0]) and not bool(extras["time_outs"][0])
    assert not env.terminations.flags[k, 1:].any()


def test_in_training_stage10_evaluation_holds_each_type_on_its_middle_tile(env):
    from deltaloco.envs import evaluate_stage10

    seen = []
    orig = env.set_eval_mode

    def spy(enabled, *, tiles=None, distance=3.2):
        if enabled:
            seen.append(tiles.clone())
        orig(enabled, tiles=tiles, distance=distance)

    env.set_eval_mode = spy
    try:
        rates = evaluate_stage10(env, lambda obs: torch.zeros(N, 12))
    finally:
        del env.set_eval_mode
    assert set(rates) == set(env.terrain_map.type_names)
    c = env.tile_lookup.shape[2]
    cols = torch.as_tensor(env.terrain_map.tiles.column)[seen[0]]
    stages = torch.as_tensor(env.terrain_map.tiles.stage)[seen[0]]
    assert (cols == c // 2).all() and (stages == 10).all()
