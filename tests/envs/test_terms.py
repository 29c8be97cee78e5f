"""Pure reward/termination/observation/command functions on hand-built state tensors."""

import math
from types import SimpleNamespace

import pytest
import torch

from deltaloco.envs import rewards, terminations
from deltaloco.envs.commands import CommandSampler
from deltaloco.envs.observations import (
    NonFiniteObservationError,
    ProprioNoise,
    build_observations,
    check_finite,
    proprioception,
)
from deltaloco.obs_layout import PROPRIO_DIM

N = 3


class _StripTerrain:
    """Steppable everywhere except the strip 1.0 <= x < 1.2 (a gap); flat at 0 m."""

    def steppable(self, xy):
        return ~((xy[..., 0] >= 1.0) & (xy[..., 0] < 1.2))

    def height(self, xy):
        return torch.where(self.steppable(xy), 0.0, -1.0)


def _state(**kw):
    s = SimpleNamespace(
        commands=torch.tensor([[1.0, 0.0, 0.0]] * N),
        base_lin_vel_b=torch.tensor([[1.0, 0.0, 0.0]] * N),
        base_ang_vel_b=torch.zeros(N, 3),
        projected_gravity=torch.tensor([[0.0, 0.0, -1.0]] * N),
        joint_vel=torch.zeros(N, 12),
        joint_torque=torch.zeros(N, 12),
        actions=torch.zeros(N, 12),
        prev_actions=torch.zeros(N, 12),
        prev_prev_actions=torch.zeros(N, 12),
        foot_pos_w=torch.zeros(N, 4, 3),
        foot_vel_w=torch.zeros(N, 4, 3),
        foot_contact=torch.ones(N, 4, dtype=torch.bool),
        stance_time=torch.zeros(N, 4),
        undesired_contact=torch.zeros(N, 9, dtype=torch.bool),
        failure_contact=torch.zeros(N, 5, dtype=torch.bool),
        terrain=_StripTerrain(),
        base_pos_w=torch.tensor([[0.0, 0.0, 0.45]] * N),
        episode_length_buf=torch.zeros(N, dtype=torch.long),
        max_episode_length=400,
    )
    for k, v in kw.items():
        setattr(s, k, v)
    return s


def test_tracking_terms_peak_at_command():
    s = _state(base_lin_vel_b=torch.tensor([[1.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.5, 0.0]]))
    r = rewards.lin_vel_tracking(s, sigma=0.25)
    assert float(r[0]) == pytest.approx(1.0)
    assert float(r[1]) == pytest.approx(math.exp(-1.0))
    assert float(r[2]) == pytest.approx(math.exp(-1.0))
    assert torch.allclose(rewards.ang_vel_tracking(s, sigma=0.25), torch.ones(N))


def test_costs_are_zero_at_rest_and_positive_otherwise():
    s = _state()
    for fn in (rewards.torque, rewards.joint_speed, rewards.action_smoothness, rewards.foot_slip):
        assert torch.equal(fn(s), torch.zeros(N))
    s.joint_torque[1, 3] = 2.0
    assert float(rewards.torque(s)[1]) == pytest.approx(4.0)
    s.actions[2] = 1.0
    assert float(rewards.action_smoothness(s)[2]) == pytest.approx(12.0 + 12.0)
    s.foot_vel_w[0, 1, 0] = 0.5
    s.foot_contact[0, 1] = False
    assert float(rewards.foot_slip(s)[0]) == 0.0  # swing feet may move
    s.foot_contact[0, 1] = True
    assert float(rewards.foot_slip(s)[0]) == pytest.approx(0.25)
    s.stance_time[:] = 0.5
    assert torch.allclose(rewards.prolonged_stance(s, threshold=0.3), torch.full((N,), 0.8))
    s.commands[:] = 0.0
    assert torch.equal(rewards.prolonged_stance(s, threshold=0.3), torch.zeros(N))
    tilted = _state(projected_gravity=torch.tensor([[math.sin(0.3), 0.0, -math.cos(0.3)]] * N))
    assert float(rewards.orientation(tilted, tolerance=0.1)[0]) == pytest.approx(0.04, abs=1e-5)


def test_edge_and_gap_terms_use_steppable():
    s = _state()
    s.foot_pos_w[0, 0, 0] = 1.1  # foot inside the gap
    s.foot_pos_w[1, 0, 0] = 0.95  # foot 5 cm before the gap edge
    gap = rewards.foot_in_gap(s)
    assert gap.tolist() == [1.0, 0.0, 0.0]
    edge = rewards.foot_edge(s, radius=0.1, num_points=8)
    assert float(edge[0]) > 0.5 and 0.0 < float(edge[1]) < 0.5 and float(edge[2]) == 0.0
    s.foot_contact[1, 0] = False
    assert float(rewards.foot_edge(s, radius=0.1)[1]) == 0.0


def _manager():
    return rewards.RewardManager(
        positive={
            "lin": {
                "_target_": "deltaloco.envs.rewards.lin_vel_tracking",
                "weight": 2.0,
                "params": {"sigma": 0.25},
            }
        },
        negative={"tau": {"_target_": "deltaloco.envs.rewards.torque", "weight": -0.5}},
        num_envs=N,
    )


def test_reward_composition_and_substep_averaging():
    m = _manager()
    s = _state()
    taus = [0.0, 1.0, 2.0, 3.0]
    for t in taus:  # four substeps with different torques
        s.joint_torque = torch.zeros(N, 12)
        s.joint_torque[:, 0] = t
        m.accumulate(s)
    failed = torch.tensor([False, True, False])
    r = m.compute(failed)
    neg = -0.5 * sum(t * t for t in taus) / 4
    expect = 2.0 * math.exp(0.1 * neg)
    assert float(r[0]) == pytest.approx(expect, rel=1e-5)
    assert float(r[1]) == pytest.approx(expect - 50.0, rel=1e-5)
    assert m.log_names[:2] == ["Reward/lin", "Reward/tau"]
    assert float(m.log_values[1]) == pytest.approx(neg)
    # sums are cleared: the next step averages only its own substeps
    m.accumulate(_state())
    assert float(m.compute(torch.zeros(N, dtype=torch.bool))[0]) == pytest.approx(2.0)


def test_reward_config_errors():
    with pytest.raises(ValueError, match="needs a weight of that sign"):
        rewards.RewardManager(
            positive={
                "lin": {
                    "_target_": "deltaloco.envs.rewards.lin_vel_tracking",
                    "weight": 1.0,
                    "params": {"sigma": 1.0},
                }
            },
            negative={"tau": {"_target_": "deltaloco.envs.rewards.torque", "weight": 0.5}},
            num_envs=N,
        )
    with pytest.raises(ValueError, match="_target_, weight"):
        rewards.RewardManager(positive={"lin": {"weight": 1.0}}, negative={}, num_envs=N)


def test_terminations_failure_vs_time_out():
    s = _state()
    s.base_pos_w[1] = torch.tensor([1.1, 0.0, -0.3])  # sank into the gap below the surrounding surface
    s.failure_contact[2, 0] = True
    s.episode_length_buf[:] = torch.tensor([400, 400, 10])
    tm = terminations.TerminationManager(
        failures={
            "contact": {"_target_": "deltaloco.envs.terminations.base_or_thigh_contact"},
            "gap": {
                "_target_": "deltaloco.envs.terminations.fell_into_gap",
                "params": {"radius": 0.25, "margin": 0.05},
            },
            "tilt": {"_target_": "deltaloco.envs.terminations.bad_orientation", "params": {"max_tilt": 1.0}},
        },
        num_envs=N,
    )
    failed, timed_out = tm.compute(s)
    assert failed.tolist() == [False, True, True]
    assert timed_out.tolist() == [True, False, False]  # env 1 failed on its last step: not a time-out
    s.projected_gravity[0] = torch.tensor([math.sin(1.2), 0.0, -math.cos(1.2)])
    assert tm.compute(s)[0].tolist() == [True, True, True]


def test_implausible_state_trips_on_each_limit_and_on_non_finite():
    n = 7
    s = SimpleNamespace(
        base_lin_vel_w=torch.full((n, 3), 0.5),
        base_ang_vel_b=torch.full((n, 3), 1.0),
        joint_vel=torch.full((n, 12), 5.0),
        joint_pos=torch.full((n, 12), 0.6),
        q_nom=torch.full((12,), 0.5),
    )
    s.base_lin_vel_w[1, 0] = 10.5  # m/s
    s.base_ang_vel_b[2] = torch.tensor([30.0, 30.0, 0.0])  # |w| 42.4 rad/s
    s.joint_vel[3, 7] = -151.0
    s.joint_pos[4, 2] = 0.5 + 6.4  # a joint that went round once
    s.joint_vel[5, 0] = float("nan")
    s.base_lin_vel_w[6] = torch.tensor([7.0, 7.0, 0.0])  # 9.9 m/s: fast but under the limit
    limits = dict(max_lin_vel=10.0, max_ang_vel=40.0, max_joint_vel=150.0, max_joint_offset=6.3)
    assert terminations.implausible_state(s, **limits).tolist() == [
        False,
        True,
        True,
        True,
        True,
        True,
        False,
    ]


def test_proprioception_order_and_observation_groups():
    n = 2
    parts = dict(
        projected_gravity=torch.full((n, 3), 1.0),
        base_ang_vel_b=torch.full((n, 3), 2.0),
        base_lin_vel_b=torch.full((n, 3), 3.0),
        joint_pos=torch.full((n, 12), 4.5),
        q_nom=torch.full((12,), 0.5),
        joint_vel=torch.full((n, 12), 5.0),
        prev_q_des=torch.full((n, 12), 6.5),
        command=torch.full((n, 3), 7.0),
    )
    p = proprioception(**parts)
    assert p.shape == (n, PROPRIO_DIM) and PROPRIO_DIM == 48  # the paper's d_p
    expect = [1.0] * 3 + [2.0] * 3 + [3.0] * 3 + [4.0] * 12 + [5.0] * 12 + [6.0] * 12 + [7.0] * 3
    assert p[0].tolist() == expect
    m = torch.zeros(n, 26, 16, 3)
    obs = build_observations(ProprioNoise(scales={"joint_vel": 0.5})(p), m, p, m)
    assert obs["policy"].shape == (n, 48 + 26 * 16 * 3) and obs["critic"].shape == obs["policy"].shape
    assert torch.equal(obs["critic"][:, :48], p)
    diff = obs["policy"][:, :48] - p
    assert diff[:, 21:33].abs().max() <= 0.5 and diff[:, 21:33].abs().max() > 0  # joint_vel only
    assert torch.equal(diff[:, :21], torch.zeros(n, 21)) and torch.equal(diff[:, 33:], torch.zeros(n, 15))
    with pytest.raises(ValueError, match="valid terms"):
        ProprioNoise(scales={"joint_speed": 0.1})


def test_nan_check_names_env_and_term():
    n = 4
    obs = build_observations(
        torch.zeros(n, 48), torch.zeros(n, 2, 3, 3), torch.zeros(n, 48), torch.zeros(n, 2, 3, 3)
    )
    check_finite(obs, 6)
    obs["policy"][2, 48 + 5] = float("nan")
    with pytest.raises(NonFiniteObservationError, match="group 'policy'.*env 2, term 'elevation_map'"):
        check_finite(obs, 6)
    obs["policy"][2, 48 + 5] = 0.0
    obs["critic"][1, 7] = float("inf")
    with pytest.raises(NonFiniteObservationError, match="env 1, term 'base_lin_vel_b'"):
        check_finite(obs, 6)


def test_commands_ranges_and_masked_resample():
    torch.manual_seed(0)
    c = CommandSampler(num_envs=500, lin_vel_x=[0.0, 1.2], lin_vel_y=[-0.3, 0.3], ang_vel_z=[-0.5, 0.5])
    c.resample(torch.ones(500, dtype=torch.bool))
    assert float(c.commands[:, 0].min()) >= 0.0 and float(c.commands[:, 0].max()) <= 1.2
    assert float(c.commands[:, 1].abs().max()) <= 0.3
    before = c.commands.clone()
    mask = torch.arange(500) % 2 == 0
    c.set_ranges(lin_vel_x=[1.0, 1.0], lin_vel_y=[0.0, 0.0], ang_vel_z=[-0.5, 0.5])
    c.resample(mask)
    assert torch.equal(c.commands[~mask], before[~mask])
    assert torch.all(c.commands[mask, 0] == 1.0) and torch.all(c.commands[mask, 1] == 0.0)
    assert float(c.commands[mask, 2].std()) > 0.2
    with pytest.raises(ValueError, match="low <= high"):
        CommandSampler(num_envs=2, lin_vel_x=[1.0, 0.0], lin_vel_y=[0, 0], ang_vel_z=[0, 0])
