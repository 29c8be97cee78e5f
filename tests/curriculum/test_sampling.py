import functools

import pytest
import torch

from deltaloco.config import compose
from deltaloco.curriculum import AdaptiveTerrainSampler, StageCurriculum


def test_probability_moves_to_failing_terrain():
    s = AdaptiveTerrainSampler(num_types=3, ema_alpha=0.1, temperature=0.25, min_prob=0.02)
    assert torch.allclose(s.probs, torch.full((3,), 1 / 3))
    stage = torch.tensor([1.0, 5.0, 5.0])
    for _ in range(50):
        s.update(torch.tensor([4.0, 4.0, 4.0]), torch.tensor([0.0, 4.0, 4.0]), stage)
    assert s.probs[0] > 0.8
    assert torch.isclose(s.probs.sum(), torch.tensor(1.0))
    assert (s.probs >= 0.02 - 1e-7).all()
    torch.manual_seed(0)
    draws = torch.bincount(s.sample(20000), minlength=3).float() / 20000
    assert torch.allclose(draws, s.probs, atol=0.02)


def test_no_episodes_leaves_success_ema_unchanged():
    s = AdaptiveTerrainSampler(num_types=2, initial_success=0.5)
    s.update(torch.zeros(2), torch.zeros(2), torch.ones(2))
    assert torch.allclose(s.success_ema, torch.tensor([0.5, 0.5]))


def test_curriculum_draws_failing_type_more_often():
    torch.manual_seed(0)
    sampler = functools.partial(AdaptiveTerrainSampler, ema_alpha=0.05, temperature=0.2)
    cur = StageCurriculum(num_envs=256, terrain_types=("easy", "hard"), sampler=sampler)
    for _ in range(30):
        success = cur.terrain_type == 0
        cur.update(torch.ones(256, dtype=torch.bool), success)
    assert cur.probs[1] > 0.7
    assert (cur.terrain_type == 1).float().mean() > 0.6
    m = cur.metrics()
    assert m["curriculum/stage/easy"] > m["curriculum/stage/hard"]
    assert m["curriculum/episodes/easy"] + m["curriculum/episodes/hard"] == 256 * 30


def test_validation_lists_valid_values():
    with pytest.raises(ValueError, match=r"min_prob must be in \[0, 1/num_types\]"):
        AdaptiveTerrainSampler(num_types=4, min_prob=0.3)
    with pytest.raises(ValueError, match="temperature"):
        AdaptiveTerrainSampler(num_types=4, temperature=0.0)


@pytest.mark.parametrize("name", ["standard", "fine"])
def test_curriculum_configs_instantiate(name):
    import hydra.utils

    cfg = compose([f"curriculum={name}"])
    assert cfg.curriculum.name == name
    assert cfg.terrain.name == name
    cur = hydra.utils.instantiate(cfg.curriculum, num_envs=8, terrain_types=["a", "b", "c"], device="cpu")
    assert isinstance(cur, StageCurriculum) and isinstance(cur.sampler, AdaptiveTerrainSampler)
    cur.update(torch.ones(8, dtype=torch.bool), torch.ones(8, dtype=torch.bool))
