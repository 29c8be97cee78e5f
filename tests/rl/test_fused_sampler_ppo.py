"""A PPO update on an encoder's fast path (DELTA's fused sampler, AME's fused and folded attention)
learns what the same update on its reference learns."""

import pytest
import torch
from rl_helpers import fill, model, observations
from rsl_rl.storage import RolloutStorage

from deltaloco.rl.ppo import SmoothPPO

DELTA = {"_target_": "deltaloco.models.delta.DeltaEncoder", "num_layers": 2, "patch_step": 0.05}
AME = {"_target_": "deltaloco.models.ame.AmeEncoder"}
FAST_PATHS = {  # encoder config, its execution option, the fast value
    "delta-fused": (DELTA, "sampler", "fused"),
    "ame-fused": (AME, "attention", "fused"),
    "ame-folded": (AME, "attention", "folded"),
}
ZERO_GRADIENT = (".b_k", ".key.bias")
"""Key biases (DELTA's ``b_k``, AME's ``key.bias``): a softmax ignores a shift shared by all keys, so their
true gradient is zero."""


def _algorithm(encoder: dict, smoothness_coef: float) -> SmoothPPO:
    torch.manual_seed(0)
    obs = observations(8)
    actor = model(obs, "actor", 12, [32, 16], encoder=encoder)
    critic = model(obs, "critic", 1, [32, 16, 8], encoder=encoder)
    with torch.no_grad():  # DELTA's offset heads off zero, so the sampling locations move with the query
        for name, param in actor.encoder.named_parameters():
            if float(param.abs().max()) == 0.0 and name.endswith("weight"):
                param.normal_(0.0, 0.3)
    storage = RolloutStorage("rl", 8, 6, obs, [12], "cpu")
    return SmoothPPO(
        actor,
        critic,
        storage,
        smoothness_coef=smoothness_coef,
        num_learning_epochs=2,
        num_mini_batches=2,
        mini_batches="envs" if smoothness_coef else "samples",
    )


@pytest.mark.parametrize("smoothness_coef", [0.0, 0.5])
@pytest.mark.parametrize("path", FAST_PATHS)
def test_update_on_a_fast_path_matches_the_reference(path, smoothness_coef):
    config, option, fast = FAST_PATHS[path]
    results = {}
    for value in ("reference", fast):
        alg = _algorithm({**config, option: value}, smoothness_coef)
        assert getattr(alg.actor.encoder, option) == value
        torch.manual_seed(1)
        fill(alg)
        before = _params(alg)
        torch.manual_seed(2)
        losses = alg.update()
        steps = {k: p - before[k] for k, p in _params(alg).items()}  # what the update changed
        results[value] = (alg.storage.actions.clone(), losses, steps, alg.learning_rate)
    (actions_r, losses_r, steps_r, lr), (actions_f, losses_f, steps_f, _) = results.values()
    torch.testing.assert_close(actions_f, actions_r, rtol=0, atol=1e-5)  # same rollout
    assert losses_r.keys() == losses_f.keys() and "surrogate" in losses_r
    for key in losses_r:
        assert losses_f[key] == pytest.approx(losses_r[key], rel=1e-5, abs=1e-6), key
    assert steps_r.keys() == steps_f.keys() and len(steps_r) > 20
    assert float(steps_r["actor.mlp.0.weight"].abs().max()) > 1e-4  # the update learned
    for key, step in steps_r.items():
        if key.endswith(ZERO_GRADIENT):
            # Adam turns a zero gradient's rounding noise into steps of up to ~lr in both runs: only bounded.
            assert float(steps_f[key].abs().max()) < 4 * lr
            continue
        # Adam divides each step by the gradient's running size, so an element whose gradient is near zero
        # moves by up to ~lr per step on float32 rounding alone (either path's summation order): the steps
        # are compared as whole tensors, relative to their size.
        rel = float((steps_f[key] - step).norm() / step.norm().clamp_min(1e-12))
        assert rel < 1e-2, (key, rel)


def _params(alg: SmoothPPO) -> dict[str, torch.Tensor]:
    return {
        f"{part}.{k}": p.detach().clone()
        for part in ("actor", "critic")
        for k, p in getattr(alg, part).named_parameters()
    }
