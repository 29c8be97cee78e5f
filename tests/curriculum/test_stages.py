import pytest
import torch

from deltaloco.curriculum import StageCurriculum


def make(n=1, types=("a",), **kw):
    return StageCurriculum(num_envs=n, terrain_types=types, **kw)


def step(cur, success, done=None):
    n = cur.num_envs
    s = torch.full((n,), bool(success)) if isinstance(success, bool) else success
    d = torch.ones(n, dtype=torch.bool) if done is None else done
    cur.update(d, s)


def test_exactly_two_successes_promote():
    cur = make()
    step(cur, True)
    assert cur.stage.item() == 1
    step(cur, True)
    assert cur.stage.item() == 2
    step(cur, True)  # streak restarted after the promotion
    assert cur.stage.item() == 2
    step(cur, True)
    assert cur.stage.item() == 3


def test_exactly_three_failures_demote_with_floor():
    cur = make(initial_stage=5)
    step(cur, False)
    step(cur, False)
    assert cur.stage.item() == 5
    step(cur, False)
    assert cur.stage.item() == 4
    low = make(initial_stage=1)
    for _ in range(6):
        step(low, False)
    assert low.stage.item() == 1


def test_streaks_reset_on_the_other_outcome():
    cur = make(initial_stage=5)
    for outcome in (True, False, True, False, False, True, False, False, True):
        step(cur, outcome)
    assert cur.stage.item() == 5


def test_only_done_envs_change():
    cur = make(n=3)
    done = torch.tensor([True, False, True])
    for _ in range(2):
        step(cur, True, done)
    assert cur.stage.tolist() == [2, 1, 2]


def test_stage_kept_per_terrain_type():
    cur = make(n=1, types=("a", "b"))
    cur.terrain_type = torch.tensor([0])
    cur.success_streak.zero_()
    # two successes on "a" promote it; the env was moved to a random type after each episode, so
    # pin the type before every update
    for _ in range(2):
        cur.terrain_type = torch.tensor([0])
        step(cur, True)
    assert cur.stage_table.tolist() == [[2, 1]]
    cur.terrain_type = torch.tensor([1])
    assert cur.stage.item() == 1
    cur.terrain_type = torch.tensor([0])
    assert cur.stage.item() == 2


def test_top_stage_resampling_frequencies():
    torch.manual_seed(0)
    n = 40000
    cur = make(n=n, initial_stage=10)
    step(cur, True)
    assert (cur.stage == 10).all()  # one success at the top does not trigger it
    step(cur, True)
    counts = torch.bincount(cur.stage, minlength=11).float() / n
    assert counts[[2, 3, 4, 5]].sum() == 0
    assert abs(counts[1].item() - 0.2) < 0.01
    for s in range(6, 11):
        assert abs(counts[s].item() - 0.8 / 5) < 0.01


def test_episode_success_rule():
    cur = make(n=4, success_ratio=0.8)
    command = torch.tensor([[1.0, 0.0, 0.0], [1.0, 0.0, 0.3], [0.6, 0.8, 0.0], [1.0, 0.0, 0.0]])
    t = torch.full((4,), 4.0)
    disp = torch.tensor([[3.3, 0.0], [3.1, 0.0], [0.0, 3.2], [4.0, 0.0]])
    failed = torch.tensor([False, False, False, True])
    ok = cur.episode_success(command=command, episode_time=t, displacement_xy=disp, failed=failed)
    assert ok.tolist() == [True, False, True, False]


def test_travel_ratio_per_type_over_ended_episodes():
    # env 0 on type a, envs 1-2 on type b; env 2 has not ended and must not count
    cur = make(n=3, types=("a", "b"))
    cur.terrain_type.copy_(torch.tensor([0, 1, 1]))
    command = torch.tensor([[1.0, 0.0, 0.0], [0.6, 0.8, 0.5], [1.0, 0.0, 0.0]])
    t = torch.tensor([4.0, 2.0, 4.0])
    disp = torch.tensor([[1.0, 0.0], [0.0, 1.5], [4.0, 0.0]])
    done = torch.tensor([True, True, False])
    cur.end_episodes(
        done, command=command, episode_time=t, displacement_xy=disp, failed=torch.zeros(3, dtype=torch.bool)
    )
    # a second batch of endings adds to the same sums: type a 1.0 + 3.0 over 4.0 + 4.0
    cur.terrain_type.copy_(torch.tensor([0, 0, 1]))
    cur.end_episodes(
        torch.tensor([True, False, False]),
        command=command,
        episode_time=t,
        displacement_xy=disp * 3.0,
        failed=torch.zeros(3, dtype=torch.bool),
    )
    m = cur.metrics()
    assert m["curriculum/travel_ratio/a"].item() == pytest.approx(4.0 / 8.0)
    # an episode that overshoots (a body flung by the solver) counts as its expected travel, no more
    cur.terrain_type.copy_(torch.tensor([0, 0, 1]))
    cur.end_episodes(
        torch.tensor([True, True, False]),
        command=command,
        episode_time=t,
        displacement_xy=torch.tensor([[1000.0, 0.0], [0.0, 0.5], [0.0, 0.0]]),
        failed=torch.ones(3, dtype=torch.bool),
    )
    assert cur.metrics()["curriculum/travel_ratio/a"].item() == pytest.approx((4.0 + 0.5) / (4.0 + 2.0))
    assert m["curriculum/travel_ratio/b"].item() == pytest.approx(1.5 / 2.0)
    # the sums restart after each metrics() call: no episodes -> NaN, not 0
    assert torch.isnan(cur.metrics()["curriculum/travel_ratio/a"])


def test_state_dict_round_trip_and_validation():
    cur = make(n=5, types=("a", "b", "c"))
    for _ in range(4):
        step(cur, torch.rand(5) < 0.7)
    other = make(n=5, types=("a", "b", "c"))
    other.load_state_dict(cur.state_dict())
    assert torch.equal(other.stage_table, cur.stage_table)
    assert torch.equal(other.terrain_type, cur.terrain_type)
    with pytest.raises(ValueError, match="terrain types"):
        make(n=5, types=("a", "b", "x")).load_state_dict(cur.state_dict())
    with pytest.raises(ValueError, match="top_resample_range"):
        make(top_resample_range=(6, 11))
    with pytest.raises(ValueError, match="unique"):
        make(types=("a", "a"))
