"""The reward terms' warp kernel against the torch terms it stands for (deltaloco.envs.reward_kernels)."""

from types import SimpleNamespace

import pytest
import torch
from env_helpers import small_env

from deltaloco.config import compose
from deltaloco.envs.reward_kernels import KERNEL_TERMS, FusedRewardTerms
from deltaloco.envs.rewards import RewardManager
from deltaloco.terrain.query import HeightQuery

N = 64


def _config_terms() -> tuple[dict, dict]:
    reward = compose([]).reward
    return dict(reward.positive), dict(reward.negative)


def _state(gen: torch.Generator) -> SimpleNamespace:
    """An env-like state whose feet sit on cell centres, on the midpoints between cells (where the
    nearest-cell lookup's tie rule decides) and off the grid (clamped)."""
    res, ox, oy, ny, nx = 0.05, -1.0, -0.5, 21, 41
    steppable = torch.rand(ny, nx, generator=gen) < 0.6
    query = HeightQuery(
        heights=torch.zeros(ny, nx), steppable=steppable, resolution=res, origin=(ox, oy), device="cpu"
    )
    cells = torch.randint(0, min(nx, ny), (N, 4, 2), generator=gen).float()
    half = (torch.rand(N, 4, 2, generator=gen) < 0.4).float() * 0.5
    far = (torch.rand(N, 4, 1, generator=gen) < 0.1).float() * 3.0
    foot_xy = torch.tensor([ox, oy]) + (cells + half) * res + far
    foot_pos = torch.cat((foot_xy, 0.02 * torch.rand(N, 4, 1, generator=gen)), dim=-1)
    commands = torch.randn(N, 3, generator=gen)
    commands[::7] = 0.0  # standing still: no prolonged-stance cost
    gravity = torch.nn.functional.normalize(
        torch.randn(N, 3, generator=gen) * 0.3 + torch.tensor([0, 0, -1.0])
    )
    gravity[0] = torch.tensor([0.0, 0.0, -1.0])  # upright: acos at the clamp
    return SimpleNamespace(
        commands=commands,
        base_lin_vel_b=torch.randn(N, 3, generator=gen),
        base_ang_vel_b=torch.randn(N, 3, generator=gen),
        projected_gravity=gravity,
        joint_vel=torch.randn(N, 12, generator=gen) * 5,
        joint_torque=torch.randn(N, 12, generator=gen) * 20,
        actions=torch.randn(N, 12, generator=gen),
        prev_actions=torch.randn(N, 12, generator=gen),
        prev_prev_actions=torch.randn(N, 12, generator=gen),
        foot_pos_w=foot_pos,
        foot_vel_w=torch.randn(N, 4, 3, generator=gen),
        foot_contact=torch.rand(N, 4, generator=gen) < 0.5,
        stance_time=torch.rand(N, 4, generator=gen) * 0.8,
        undesired_contact=torch.rand(N, 9, generator=gen) < 0.2,
        terrain=query,
    )


def _managers(positive: dict, negative: dict) -> tuple[RewardManager, RewardManager]:
    kw = dict(positive=positive, negative=negative, num_envs=N, device="cpu")
    return RewardManager(**kw, fused=True), RewardManager(**kw)


def test_every_configured_term_has_a_kernel_and_gives_the_torch_terms():
    positive, negative = _config_terms()
    fused, ref = _managers(positive, negative)
    assert fused.fused is not None and ref.fused is None
    gen = torch.Generator().manual_seed(0)
    failed = torch.rand(N, generator=gen) < 0.1
    for _ in range(2):  # two substeps of different states into the same sums
        env = _state(gen)
        fused.accumulate(env)
        ref.accumulate(env)
    torch.testing.assert_close(fused._sums, ref._sums, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(fused.compute(failed), ref.compute(failed), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(fused.terms, ref.terms, rtol=1e-5, atol=1e-6)
    # the terrain lookups are decisions, not roundings: the counts agree exactly
    for name in ("foot_in_gap", "foot_edge", "undesired_contacts"):
        row = ref.names.index(name)
        assert torch.equal(fused.terms[row], ref.terms[row]), name
        assert bool(ref.terms[row].ne(0).any()), name


def test_non_default_parameters_reach_the_kernel():
    positive, negative = _config_terms()
    positive["lin_vel_tracking"] = {**positive["lin_vel_tracking"], "params": {"sigma": 0.7}}
    negative["foot_edge"] = {**negative["foot_edge"], "params": {"radius": 0.07, "num_points": 5}}
    negative["prolonged_stance"] = {**negative["prolonged_stance"], "params": {"threshold": 0.1}}
    negative["orientation"] = {"_target_": "deltaloco.envs.rewards.orientation", "weight": -0.5}  # default
    fused, ref = _managers(positive, negative)
    env = _state(torch.Generator().manual_seed(1))
    fused.accumulate(env)
    ref.accumulate(env)
    torch.testing.assert_close(fused._sums, ref._sums, rtol=1e-5, atol=1e-6)


def test_a_term_without_a_kernel_runs_on_the_torch_terms():
    positive, negative = _config_terms()
    negative["my_cost"] = {"_target_": "deltaloco.envs.rewards.torque", "weight": -1.0}
    assert RewardManager(positive=positive, negative=negative, num_envs=2, fused=True).fused is not None
    negative["my_cost"] = {"_target_": "torch.linalg.norm", "weight": -1.0}  # not a kernel term
    assert RewardManager(positive=positive, negative=negative, num_envs=2, fused=True).fused is None
    negative.pop("my_cost")
    negative["edge_2"] = dict(negative["foot_edge"])  # a second ring
    assert RewardManager(positive=positive, negative=negative, num_envs=2, fused=True).fused is None
    assert len(KERNEL_TERMS) == 12


def test_the_env_accumulates_with_the_kernel_and_matches_its_torch_terms():
    env = small_env(3)
    assert isinstance(env.rewards.fused, FusedRewardTerms)  # env.fused_kernels: true, the default
    for _ in range(3):
        env.step(torch.randn(3, 12))
    env.foot_contact.copy_(torch.tensor([[1, 0, 1, 1], [0, 1, 1, 0], [1, 1, 1, 1]], dtype=torch.bool))
    sums = env.rewards._sums
    start = sums.clone()
    env.rewards.accumulate(env)
    fused = sums - start
    sums.copy_(start)
    kernel, env.rewards.fused = env.rewards.fused, None
    try:
        env.rewards.accumulate(env)
    finally:
        env.rewards.fused = kernel
    torch.testing.assert_close(fused, sums - start, rtol=1e-5, atol=1e-6)
    assert bool((fused != 0).any())


def test_the_kernel_refuses_another_sums_buffer():
    positive, negative = _config_terms()
    fused, _ = _managers(positive, negative)
    env = _state(torch.Generator().manual_seed(2))
    fused.accumulate(env)
    with pytest.raises(ValueError, match="sums must be the buffer of the first call"):
        fused.fused.accumulate(env, torch.zeros_like(fused._sums))
