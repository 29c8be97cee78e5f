import pytest
import torch
from rl_helpers import algorithm, fill

from deltaloco.rl.ppo import smoothness_loss


def test_smoothness_loss_value_and_episode_boundaries():
    mu = torch.zeros(3, 2, 1)
    mu[1, 0, 0] = 1.0  # env 0: 0 -> 1 -> 0 within one episode
    mu[1, 1, 0] = 5.0  # env 1: its step 0 ended an episode, so 0 -> 5 is not a pair
    mu[2, 1, 0] = 7.0
    dones = torch.tensor([[0, 1], [0, 0], [0, 0]])
    # valid pairs: env0 (0,1): 1, env0 (1,2): 1, env1 (1,2): 4 -> mean 2
    assert torch.isclose(smoothness_loss(mu, dones), torch.tensor(2.0))
    with pytest.raises(ValueError, match=r"\(T, n, A\)"):
        smoothness_loss(torch.zeros(3, 2), dones)


def test_smoothness_gradient_sign():
    mu = torch.tensor([[[0.0]], [[1.0]]], requires_grad=True)
    smoothness_loss(mu, torch.zeros(2, 1)).backward()
    # d/dmu_0 (mu_1 - mu_0)^2 = -2: descending pulls mu_0 up towards mu_1, mu_1 down towards mu_0
    assert mu.grad[0, 0, 0] == -2.0 and mu.grad[1, 0, 0] == 2.0


def test_term_adds_exactly_its_gradient_in_zero_grad(seeded):
    coef = 0.7
    alg = algorithm(smoothness_coef=coef)
    fill(alg)
    t, n = alg.storage.num_transitions_per_env, alg.storage.num_envs
    alg._plan = torch.arange(n).repeat(alg.num_learning_epochs, 1)
    alg._calls = 0
    alg._smooth_sum = torch.zeros(())
    alg.optimizer.zero_grad()
    hooked = [None if p.grad is None else p.grad.clone() for p in alg.actor.parameters()]
    envs = torch.arange(n // alg.num_mini_batches)
    obs = alg.storage.observations[:, envs]
    mu = alg.actor(obs.flatten(0, 1)).reshape(t, envs.numel(), -1)
    grads = torch.autograd.grad(
        coef * smoothness_loss(mu, alg.storage.dones[:, envs, 0]),
        list(alg.actor.parameters()),
        allow_unused=True,
    )
    compared = 0
    for h, g in zip(hooked, grads):
        if g is None:
            assert h is None or torch.all(h == 0)
            continue
        assert torch.allclose(h, g, atol=1e-6)
        compared += 1
    assert compared > 0
    alg._plan = None
    alg.optimizer.zero_grad()  # outside update(): plain zero_grad
    assert all(p.grad is None for p in alg.actor.parameters())


def test_smoothness_changes_the_update_and_descends(seeded):
    results = {}
    for coef in (0.0, 50.0):
        torch.manual_seed(1)
        alg = algorithm(smoothness_coef=coef, learning_rate=1e-3, schedule="fixed")
        fill(alg, done_prob=0.0)
        obs, dones = alg.storage.observations, alg.storage.dones[..., 0]
        t, n = obs.batch_size
        with torch.no_grad():
            before = smoothness_loss(alg.actor(obs.flatten(0, 1)).reshape(t, n, -1), dones)
        losses = alg.update()
        with torch.no_grad():
            after = smoothness_loss(alg.actor(obs.flatten(0, 1)).reshape(t, n, -1), dones)
        results[coef] = (before, after, [p.detach().clone() for p in alg.actor.parameters()], losses)
    assert "smoothness" not in results[0.0][3] and results[50.0][3]["smoothness"] > 0
    assert torch.isclose(results[0.0][0], results[50.0][0])  # same start
    assert any(not torch.allclose(a, b) for a, b in zip(results[0.0][2], results[50.0][2]))
    assert results[50.0][1] < results[50.0][0]
    assert results[50.0][1] < results[0.0][1]


def test_rejects_bad_options():
    with pytest.raises(ValueError, match="smoothness_coef"):
        algorithm(smoothness_coef=-1.0)
