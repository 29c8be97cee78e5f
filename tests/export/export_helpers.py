"""A run directory with a real (freshly initialised, then perturbed) actor checkpoint, for export/play tests."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from omegaconf import OmegaConf

from deltaloco.config import compose
from deltaloco.deploy import build_actor, random_inputs


def perturbed_actor(cfg, seed: int = 0):
    """The actor of ``cfg`` with non-trivial normaliser statistics, non-zero DELTA offset heads and an
    output layer scaled up so the action means are O(1) (std ~1, like a trained policy; a fresh one gives ~0.1)."""
    torch.manual_seed(seed)
    actor = build_actor(cfg)
    actor.train()
    p, _ = random_inputs(512, rows=actor.map_rows, cols=actor.map_cols, length_x=2.0, length_y=1.2)
    actor.obs_normalizer.update(p)
    actor.eval()
    with torch.no_grad():
        for name, param in actor.named_parameters():
            if name.startswith("encoder.") and float(param.abs().max()) == 0.0:
                param.normal_(0.0, 0.3)  # the zero-initialised offset / refinement heads
        last = [m for m in actor.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.weight.mul_(10.0)
    return actor


def make_run(root: Path, overrides=(), *, iteration: int = 7, seed: int = 0):
    """``root/run`` with config.yaml, status.json and checkpoints/model_<iteration>.pt; returns (dir, actor)."""
    cfg = compose(list(overrides))
    run = root / "run"
    (run / "checkpoints").mkdir(parents=True)
    OmegaConf.save(cfg, run / "config.yaml", resolve=True)
    (run / "status.json").write_text(json.dumps({"state": "finished", "commit": "abc123"}))
    actor = perturbed_actor(cfg, seed)
    torch.save(
        {"actor_state_dict": actor.state_dict(), "iter": iteration, "infos": None},
        run / "checkpoints" / f"model_{iteration}.pt",
    )
    return run, actor
