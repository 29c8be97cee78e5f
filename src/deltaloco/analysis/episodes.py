"""``python -m deltaloco.analysis.episodes run=<run dir | checkpoint>``: how training episodes end.

Rolls a checkpoint's policy out on the run's own training env and curriculum (its ``config.yaml``, a
small number of envs, CPU by default) and records every episode that ends: terrain type and stage,
command, duration, base displacement, the expected travel ``|v_cmd_xy| t``, their ratio, whether it
failed and whether the curriculum's success rule counted it. Answers "why does the curriculum not
promote": a policy that stands scores a travel ratio near 0 on its time-outs, one that walks but falls
shows failures. ``deterministic=true`` rolls out the action mean (the deployed policy), the default samples
the training distribution (what PPO and the curriculum see).

    python -m deltaloco.analysis.episodes run=runs/gpu/delta-26x16-standard-s0 envs=64 steps=450

Prints a per-terrain summary; ``out=<file>`` writes the per-episode table to a new CSV (never overwritten).
Envs start at random points of their first episode, as in training, so the first endings are short.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import torch
from omegaconf import DictConfig

from deltaloco.analysis.checkpoint_runner import checkpoint_options, new_output
from deltaloco.cli import run_tool

COLUMNS = (
    "terrain",
    "stage",
    "v_x",
    "v_y",
    "omega_z",
    "time_s",
    "travelled_m",
    "expected_m",
    "travel_ratio",
    "failed",
    "success",
)


class EpisodeRecorder:
    """Wraps a curriculum's ``end_episodes`` and keeps one row per ending episode (tensors, batched)."""

    def __init__(self, curriculum: Any) -> None:
        self.curriculum = curriculum
        self._end = curriculum.end_episodes
        self.rows: list[torch.Tensor] = []

    def __call__(self, done: torch.Tensor, **kw: torch.Tensor) -> torch.Tensor:
        cur = self.curriculum
        types, stage = cur.terrain_type.clone(), cur.stage.clone()  # before update() redraws them
        success = self._end(done, **kw)
        d = done.bool()
        cmd, t = kw["command"], kw["episode_time"]
        travelled, expected = cur.travel_distances(cmd, t, kw["displacement_xy"])
        ratio = travelled / expected.clamp(min=1e-9)
        cols = (types, stage, cmd[:, 0], cmd[:, 1], cmd[:, 2], t, travelled, expected, ratio)
        row = torch.stack([c.float() for c in cols] + [kw["failed"].float(), success.float()], dim=-1)
        self.rows.append(row[d].cpu())
        return success

    def table(self) -> pd.DataFrame:
        data = torch.cat(self.rows) if self.rows else torch.zeros(0, len(COLUMNS))
        df = pd.DataFrame(data.numpy(), columns=list(COLUMNS))
        names = list(self.curriculum.terrain_types)
        df["terrain"] = [names[int(k)] for k in df["terrain"]]
        df["stage"] = df["stage"].astype(int)
        df["failed"] = df["failed"].astype(bool)
        df["success"] = df["success"].astype(bool)
        return df


def record(
    target: str | Path,
    *,
    envs: int = 64,
    steps: int = 450,
    deterministic: bool = False,
    device: str = "cpu",
    seed: int = 0,
    iteration: int | None = None,
    overrides: Sequence[str] = (),
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """``steps`` policy steps of ``envs`` envs; returns the per-episode table and the provenance dict."""
    from deltaloco.analysis.checkpoint_runner import checkpoint_runner
    from deltaloco.provenance import device_name, git_commit, utc_now

    if steps < 1:
        raise ValueError(f"steps must be a positive number of policy steps, got {steps}")
    with checkpoint_runner(
        target, envs=envs, device=device, seed=seed, iteration=iteration, overrides=overrides
    ) as loaded:
        env, runner = loaded.env, loaded.runner
        recorder = EpisodeRecorder(env.curriculum)
        env.curriculum.end_episodes = recorder
        policy = runner.get_inference_policy(device) if deterministic else runner.alg.act
        obs = env.get_observations()
        with torch.inference_mode():
            for _ in range(steps):
                obs, *_ = env.step(policy(obs))
        meta = {
            "checkpoint": str(loaded.ref.path),
            "iteration": loaded.ref.iteration,
            "envs": envs,
            "steps": steps,
            "deterministic": deterministic,
            "overrides": " ".join(overrides) or "none",
            "success_ratio": float(env.curriculum.success_ratio),
            "seed": seed,
            "device_name": device_name(device),
            "commit": git_commit(),
            "date": utc_now(),
        }
    return recorder.table(), meta


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    """Per terrain (and ``all``): episodes, failed share, success share, and over the episodes that ran to
    the time-out the mean travel ratio and the share at or above the success rule's ratio."""
    full = df.assign(timeout=~df["failed"])
    groups = [(name, g) for name, g in full.groupby("terrain")] + [("all", full)]
    rows = []
    for name, g in groups:
        to = g[g["timeout"]]
        rows.append(
            {
                "terrain": name,
                "episodes": len(g),
                "failed": g["failed"].mean() if len(g) else float("nan"),
                "success": g["success"].mean() if len(g) else float("nan"),
                "timeouts": len(to),
                "timeout_travel_ratio": to["travel_ratio"].mean() if len(to) else float("nan"),
                "timeout_speed_m_s": (to["travelled_m"] / to["time_s"]).mean() if len(to) else float("nan"),
                "timeout_cmd_m_s": (to["expected_m"] / to["time_s"]).mean() if len(to) else float("nan"),
            }
        )
    return pd.DataFrame(rows)


PROG = "python -m deltaloco.analysis.episodes"


def _episodes(cfg: DictConfig) -> None:
    out = new_output(cfg.out)
    df, meta = record(**checkpoint_options(cfg), steps=int(cfg.steps), deterministic=bool(cfg.deterministic))
    policy = "action mean" if meta["deterministic"] else "sampled actions"
    print(
        f"{meta['checkpoint']} (iteration {meta['iteration']}): {meta['envs']} envs x {meta['steps']} steps, "
        f"{policy}, on {meta['device_name']}; success rule: travel ratio >= {meta['success_ratio']:g} "
        "and no failure"
    )
    print(summarise(df).to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "x") as f:
            for key, value in meta.items():
                f.write(f"# {key}: {value}\n")
            df.to_csv(f, index=False)
        print(f"wrote {out}")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m deltaloco.analysis.episodes run=... [key=value ...]`` (conf/analysis/episodes.yaml)."""
    return run_tool(PROG, "analysis/episodes", _episodes, argv, doc=__doc__)


if __name__ == "__main__":
    raise SystemExit(main())
