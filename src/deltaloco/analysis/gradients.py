"""``python -m deltaloco.analysis.gradients run=<run dir | checkpoint>``: which loss shapes which parameters.

With a shared terrain encoder (``share_encoder: true``, the paper's setting) the encoder receives the
gradients of PPO's surrogate (through the actor) and of the value loss (through the critic), and rsl-rl
clips ``actor.parameters()``, encoder included, as one group. This diagnostic collects one rollout with
the checkpoint's policy (on a small number of envs, CPU by default), evaluates the terms of PPO's loss on
it exactly as ``rsl_rl.algorithms.PPO.update`` does (clipped surrogate, clipped value loss times
``value_loss_coef``, entropy times ``entropy_coef``) and prints the gradient norm of each term over each
parameter group: ``encoder``, ``actor_head`` (the actor MLP and the action std) and ``critic_head``; then
how far one optimizer step on each term alone moves the policy (KL of the action distribution, the
quantity rsl-rl's adaptive learning-rate schedule reacts to).

    python -m deltaloco.analysis.gradients run=runs/delta-26x16-standard-s0 envs=64 lr=[1e-4,1e-3]

A diagnostic for researchers, not a table of the paper: nothing is written unless ``out=`` names a new
JSON file (an existing file is never overwritten).
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from deltaloco.analysis.checkpoint_runner import checkpoint_options, new_output
from deltaloco.cli import run_tool

GROUPS = ("encoder", "actor_head", "critic_head")
TERMS = ("surrogate", "value", "entropy")


def loss_terms(alg: Any, batch: Any) -> dict[str, torch.Tensor]:
    """PPO's weighted loss terms on one mini-batch ``batch`` (rsl-rl ``RolloutStorage.Batch``), as rsl-rl's
    ``PPO.update`` forms them: ``{"surrogate", "value" (times value_loss_coef), "entropy" (times
    -entropy_coef)}``; their sum is PPO's ``loss``."""
    actor, critic = alg.actor, alg.critic
    actor(batch.observations, stochastic_output=True)
    log_prob = actor.get_output_log_prob(batch.actions)
    values = critic(batch.observations)
    ratio = torch.exp(log_prob - torch.squeeze(batch.old_actions_log_prob))
    adv = torch.squeeze(batch.advantages)
    clip = alg.clip_param
    surrogate = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1.0 - clip, 1.0 + clip)).mean()
    if alg.use_clipped_value_loss:
        clipped = batch.values + (values - batch.values).clamp(-clip, clip)
        value = torch.max((values - batch.returns).pow(2), (clipped - batch.returns).pow(2)).mean()
    else:
        value = (batch.returns - values).pow(2).mean()
    return {
        "surrogate": surrogate,
        "value": alg.value_loss_coef * value,
        "entropy": -alg.entropy_coef * actor.output_entropy.mean(),
    }


def parameter_groups(alg: Any) -> dict[str, list[torch.nn.Parameter]]:
    """``encoder`` (the actor's, shared with the critic when ``share_encoder``), ``actor_head`` (every other
    actor parameter) and ``critic_head`` (the critic's own; its encoder too when not shared)."""
    encoder = list(alg.actor.encoder.parameters())
    ids = {id(p) for p in encoder}
    actor = [p for p in alg.actor.parameters() if id(p) not in ids and p.requires_grad]
    critic = [p for p in alg.critic.parameters() if id(p) not in ids and p.requires_grad]
    return {"encoder": encoder, "actor_head": actor, "critic_head": critic}


def gradient_split(alg: Any, batch: Any) -> dict[str, Any]:
    """``{"norms": {term: {group: L2 norm}}, "losses": {term: value}}`` of one mini-batch."""
    terms = loss_terms(alg, batch)
    groups = parameter_groups(alg)
    flat = [p for g in GROUPS for p in groups[g]]
    norms: dict[str, dict[str, float]] = {}
    for name in TERMS:
        grads = torch.autograd.grad(terms[name], flat, retain_graph=True, allow_unused=True)
        per: dict[str, float] = {}
        i = 0
        for g in GROUPS:
            chunk = grads[i : i + len(groups[g])]
            i += len(groups[g])
            per[g] = math.sqrt(sum(float(x.double().pow(2).sum()) for x in chunk if x is not None))
        norms[name] = per
    return {"norms": norms, "losses": {k: float(v.detach()) for k, v in terms.items()}}


def _optimizer(alg: Any) -> Any:
    return getattr(alg.optimizer, "inner", alg.optimizer)  # SmoothPPO wraps rsl-rl's optimizer


def _adam_step(alg: Any, loss: torch.Tensor) -> None:
    """One optimizer step on ``loss`` with rsl-rl's clipping (actor and critic groups to ``max_grad_norm``)."""
    optimizer = _optimizer(alg)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(alg.actor.parameters(), alg.max_grad_norm)
    torch.nn.utils.clip_grad_norm_(alg.critic.parameters(), alg.max_grad_norm)
    optimizer.step()


def _kl_after_step(
    alg: Any,
    batch: Any,
    learning_rates: Sequence[float],
    cases: Sequence[str],
    take_step: Callable[[str], None],
) -> dict[str, dict[str, float]]:
    """``{lr: {case: mean KL(old || new)}}``: for every learning rate and case, the loaded state (models and
    optimizer, Adam moments included) is restored, ``take_step(case)`` runs, and the action distribution on
    the batch is compared with the loaded policy's. The loaded state is restored at the end."""
    actor, critic, optimizer = alg.actor, alg.critic, _optimizer(alg)
    saved = [copy.deepcopy(m.state_dict()) for m in (actor, critic, optimizer)]
    with torch.no_grad():
        actor(batch.observations, stochastic_output=True)
        old = tuple(t.clone() for t in actor.output_distribution_params)
    out: dict[str, dict[str, float]] = {}
    try:
        for lr in learning_rates:
            row: dict[str, float] = {}
            for case in cases:
                for module, state in zip((actor, critic, optimizer), saved):
                    module.load_state_dict(state)
                for group in optimizer.param_groups:
                    group["lr"] = float(lr)
                take_step(case)
                with torch.no_grad():
                    actor(batch.observations, stochastic_output=True)
                    row[case] = float(actor.get_kl_divergence(old, actor.output_distribution_params).mean())
            out[f"{float(lr):g}"] = row
    finally:
        for module, state in zip((actor, critic, optimizer), saved):
            module.load_state_dict(state)
    return out


def step_kl(alg: Any, batch: Any, learning_rates: Sequence[float]) -> dict[str, dict[str, float]]:
    """How far one optimizer step on each loss term alone (and on their sum, ``all``) moves the policy:
    ``{lr: {term: mean KL(old || new) of the action distribution on the batch}}``.

    Each step starts from the loaded state (models and optimizer, Adam moments included), clips like
    rsl-rl (actor group and critic group to ``max_grad_norm``) and is undone afterwards. rsl-rl's adaptive
    schedule lowers the learning rate when a mini-batch's KL exceeds ``2 * desired_kl``."""

    def take_step(name: str) -> None:
        terms = loss_terms(alg, batch)
        _adam_step(alg, sum(terms.values()) if name == "all" else terms[name])

    return _kl_after_step(alg, batch, learning_rates, (*TERMS, "all"), take_step)


def group_step_kl(alg: Any, batch: Any, learning_rates: Sequence[float]) -> dict[str, dict[str, float]]:
    """Which parameters the policy's step size lives in: ``{lr: {group: KL}}`` for ``encoder`` and
    ``actor_head``, the KL(old || new) of one optimizer step on PPO's whole loss (as in :func:`step_kl`)
    after which only that group keeps its new values (every other parameter is put back)."""
    groups = parameter_groups(alg)

    def take_step(name: str) -> None:
        keep = {id(p) for p in groups[name]}
        others = [p for p in (*alg.actor.parameters(), *alg.critic.parameters()) if id(p) not in keep]
        before = [p.detach().clone() for p in others]
        _adam_step(alg, sum(loss_terms(alg, batch).values()))
        with torch.no_grad():
            for p, b in zip(others, before):
                p.copy_(b)

    return _kl_after_step(alg, batch, learning_rates, ("encoder", "actor_head"), take_step)


def analyse(
    target: str | Path,
    *,
    envs: int = 64,
    device: str = "cpu",
    seed: int = 0,
    iteration: int | None = None,
    overrides: Sequence[str] = (),
    learning_rates: Sequence[float] = (),
) -> dict[str, Any]:
    """Roll the checkpoint's policy out for one PPO rollout (``train.runner.num_steps_per_env`` steps of
    ``envs`` envs), split the gradient of its full-batch PPO loss and measure :func:`step_kl` at the
    checkpoint's learning rate and ``learning_rates``; returns the report dict."""
    from deltaloco.analysis.checkpoint_runner import checkpoint_runner
    from deltaloco.provenance import device_name, git_commit, utc_now

    with checkpoint_runner(
        target, envs=envs, device=device, seed=seed, iteration=iteration, overrides=overrides
    ) as loaded:
        ref, cfg, env, runner = loaded.ref, loaded.cfg, loaded.env, loaded.runner
        alg = runner.alg
        obs = env.get_observations()
        with torch.inference_mode():
            for _ in range(alg.storage.num_transitions_per_env):
                obs, rewards, dones, extras = env.step(alg.act(obs))
                alg.process_env_step(obs, rewards, dones, extras)
            alg.compute_returns(obs)
        batch = next(iter(type(alg.storage).mini_batch_generator(alg.storage, 1, 1)))
        report = gradient_split(alg, batch)
        rates = [float(alg.learning_rate), *(float(x) for x in learning_rates)]
        report["step_kl"] = step_kl(alg, batch, rates)
        report["group_step_kl"] = group_step_kl(alg, batch, [0.0, *rates])
        report["checkpoint_learning_rate"] = float(alg.learning_rate)
        report["desired_kl"] = alg.desired_kl
    report.update(
        checkpoint=str(ref.path),
        iteration=ref.iteration,
        envs=envs,
        steps=int(cfg.train.runner.num_steps_per_env),
        share_encoder=bool(OmegaConf.select(cfg, "train.runner.algorithm.share_encoder", default=True)),
        max_grad_norm=float(alg.max_grad_norm),
        overrides=list(overrides),
        device=device,
        device_name=device_name(device),
        commit=git_commit(),
        date=utc_now(),
    )
    return report


def render(report: dict[str, Any]) -> str:
    """The report as a text table (rows: loss terms; columns: parameter groups)."""
    lines = [
        f"{report['checkpoint']} (iteration {report['iteration']}), {report['envs']} envs x "
        f"{report['steps']} steps on {report['device_name']}, share_encoder={report['share_encoder']}",
        f"{'gradient norm':<16}" + "".join(f"{g:>14}" for g in GROUPS) + f"{'loss':>12}",
    ]
    for term in TERMS:
        row = report["norms"][term]
        lines.append(
            f"{term:<16}" + "".join(f"{row[g]:>14.4g}" for g in GROUPS) + f"{report['losses'][term]:>12.4g}"
        )
    lines.append(
        f"rsl-rl clips actor.parameters() (encoder + actor_head) and the critic's to {report['max_grad_norm']:g} "
        "each"
    )
    lines.append(
        f"KL(old || new) of one optimizer step on each term alone (checkpoint lr "
        f"{report['checkpoint_learning_rate']:g}, desired_kl {report['desired_kl']}):"
    )
    lines.append(f"{'lr':<16}" + "".join(f"{t:>14}" for t in (*TERMS, "all")))
    for lr, row in report["step_kl"].items():
        lines.append(f"{lr:<16}" + "".join(f"{row[t]:>14.4g}" for t in (*TERMS, "all")))
    lines.append("KL(old || new) of one optimizer step on the whole loss, only this group's parameters kept:")
    lines.append(f"{'lr':<16}" + "".join(f"{g:>14}" for g in ("encoder", "actor_head")))
    for lr, row in report.get("group_step_kl", {}).items():
        lines.append(f"{lr:<16}" + "".join(f"{row[g]:>14.4g}" for g in ("encoder", "actor_head")))
    return "\n".join(lines)


PROG = "python -m deltaloco.analysis.gradients"


def _gradients(cfg: DictConfig) -> None:
    out = new_output(cfg.out)
    report = analyse(**checkpoint_options(cfg), learning_rates=[float(x) for x in cfg.lr])
    print(render(report))
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "x") as f:
            json.dump(report, f, indent=2)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m deltaloco.analysis.gradients run=... [key=value ...]`` (conf/analysis/gradients.yaml)."""
    return run_tool(PROG, "analysis/gradients", _gradients, argv, doc=__doc__)


if __name__ == "__main__":
    raise SystemExit(main())
