"""deltaloco.analysis.gradients: its loss terms are PPO's loss, split by parameter group."""

import torch
from rl_helpers import fill, model, observations
from rsl_rl.storage import RolloutStorage

from deltaloco.analysis.gradients import GROUPS, gradient_split, loss_terms, parameter_groups, step_kl
from deltaloco.rl.ppo import SmoothPPO


def _algorithm(share_encoder: bool) -> SmoothPPO:
    obs = observations(8)
    actor = model(obs, "actor", 12, [32, 16])
    critic = model(obs, "critic", 1, [32, 16, 8])
    storage = RolloutStorage("rl", 8, 6, obs, [12], "cpu")
    return SmoothPPO(
        actor,
        critic,
        storage,
        share_encoder=share_encoder,
        num_learning_epochs=1,
        num_mini_batches=1,
        schedule="fixed",
        entropy_coef=0.01,
    )


def _filled(share_encoder: bool):
    """A seeded algorithm with one random rollout, and that rollout as one full-batch mini-batch."""
    torch.manual_seed(0)
    alg = _algorithm(share_encoder=share_encoder)
    fill(alg)
    return alg, next(iter(RolloutStorage.mini_batch_generator(alg.storage, 1, 1)))


def test_terms_sum_to_the_gradient_ppo_steps_with(monkeypatch):
    alg, batch = _filled(True)
    params = [p for g in GROUPS for p in parameter_groups(alg)[g]]
    ours = torch.autograd.grad(sum(loss_terms(alg, batch).values()), params, allow_unused=True)
    seen = {}

    def record(parameters, max_norm, *a, **k):  # the gradient PPO is about to clip
        for p in parameters:
            if p.grad is not None:
                seen[id(p)] = p.grad.clone()
        return torch.zeros(())

    monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", record)
    alg.update()  # one epoch of one mini-batch: all samples (a permutation; the loss is a mean)
    compared = 0
    for p, g in zip(params, ours):
        if g is None:
            assert id(p) not in seen or torch.all(seen[id(p)] == 0)
            continue
        assert torch.allclose(seen[id(p)], g, atol=1e-6, rtol=1e-4)
        compared += 1
    assert compared > 0


def test_shared_encoder_gets_the_value_gradient_and_an_own_one_does_not():
    norms = {}
    for share in (True, False):
        alg, batch = _filled(share)
        norms[share] = gradient_split(alg, batch)["norms"]
    shared, own = norms[True], norms[False]
    assert shared["value"]["encoder"] > 0 and own["value"]["encoder"] == 0
    assert own["value"]["critic_head"] > 0  # the critic's own encoder counts as critic_head when not shared
    for n in (shared, own):
        assert n["surrogate"]["encoder"] > 0 and n["surrogate"]["critic_head"] == 0
        assert (
            n["value"]["actor_head"] == 0 and n["entropy"]["encoder"] == 0 and n["entropy"]["actor_head"] > 0
        )


def test_step_kl_moves_the_policy_only_through_actor_parameters_and_restores_state():
    kls = {}
    for share in (True, False):
        alg, batch = _filled(share)
        before = [p.detach().clone() for p in (*alg.actor.parameters(), *alg.critic.parameters())]
        kls[share] = step_kl(alg, batch, [1e-3, 1e-2])
        after = [p.detach() for p in (*alg.actor.parameters(), *alg.critic.parameters())]
        assert all(torch.equal(a, b) for a, b in zip(before, after))
    for share in (True, False):
        for row in kls[share].values():
            assert row["surrogate"] > 0 and row["all"] > 0
    # a value step moves the actor only through a shared encoder
    assert kls[True]["0.01"]["value"] > 0 and kls[False]["0.01"]["value"] == 0
    assert kls[True]["0.01"]["surrogate"] > kls[True]["0.001"]["surrogate"]
