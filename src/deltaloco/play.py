"""``python -m deltaloco.play run=<run dir | checkpoint> [type=T stage=S | course=C] [seconds=S] [set.<key>=<value>]``

Runs the trained actor deterministically in ``num_envs`` envs held on one tile of the training grid
(terrain type + stage) or on one of the mixed evaluation courses, and writes an H.264 MP4 and a PNG
contact sheet of the rollout, rendered headless (matplotlib, no display, no GL; CPU or GPU machine).
Overrides are Hydra's, of ``conf/play.yaml``; ``set.<key>=<value>`` (``set.terrain=fine`` swaps a group)
applies to the run's stored config for the env only; the policy always uses the stored config. Commands
follow ``env.eval_commands`` (v_x = 1 m/s, omega_z ~ U(-0.5, 0.5) rad/s by default;
``set.env.eval_commands.ang_vel_z=[0.0,0.0]`` walks straight). See docs/export.md.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from deltaloco.cli import run_overrides, run_tool
from deltaloco.deploy.policy import DeployablePolicy
from deltaloco.rundir import load_policy

POLICY_RATE_HZ = 100
VALID_FPS = tuple(f for f in range(1, POLICY_RATE_HZ + 1) if POLICY_RATE_HZ % f == 0)
MAX_ENVS = 4
SHEET_FRAMES = 12


def apply_overrides(cfg: DictConfig, overrides: Sequence[str]) -> DictConfig:
    """A new config: ``cfg`` with ``key=value`` overrides (values parsed as YAML) and ``group=option``
    swaps of whole config groups (composed from ``conf/<group>/<option>.yaml``). ``cfg`` is not mutated.

    Raises:
        ValueError: a malformed override, an unknown key, or an unknown group option (valid ones listed).
    """
    from deltaloco.config import compose, conf_dir, group_options

    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    groups = {p.name for p in conf_dir().iterdir() if p.is_dir()}
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"override {item!r} is not key=value")
        if key in groups:
            if value not in group_options(key):
                raise ValueError(f"unknown {key} option {value!r}; valid: {group_options(key)}")
            node = OmegaConf.to_container(compose([f"{key}={value}"])[key], resolve=True)
            out = OmegaConf.merge(out, {key: None})
            out[key] = node
            continue
        if OmegaConf.select(out, key, default="__missing__") == "__missing__":
            raise ValueError(f"override {item!r}: no key {key!r} in the run's config")
        out = OmegaConf.merge(out, OmegaConf.from_dotlist([item]))
    return out  # type: ignore[return-value]


@dataclass(frozen=True)
class PlayResult:
    video: Path
    sheet: Path
    frames: int
    fps: int
    resets: list[int]
    forward_travel: list[float]


def _terrain_and_tile(cfg: DictConfig, *, terrain_type: str | None, stage: int | None, course: str | None):
    from deltaloco.terrain import build_courses, build_training_grid

    if course is not None:
        if terrain_type is not None or stage is not None:
            raise ValueError("give either course=... or type=.../stage=..., not both")
        terrain = build_courses(cfg.terrain, seed=int(cfg.seed))
        return terrain, terrain.tile_index(course, 0), course
    terrain = build_training_grid(cfg.terrain, seed=int(cfg.seed))
    name = terrain_type or terrain.type_names[0]
    stages = sorted({int(s) for s in cfg.terrain.grid.stages})
    stage = stages[-1] if stage is None else int(stage)
    return terrain, terrain.tile_index(name, stage), f"{name} stage {stage}"


def play(
    path: str | Path,
    *,
    overrides: Sequence[str] = (),
    terrain_type: str | None = None,
    stage: int | None = None,
    course: str | None = None,
    seconds: float = 8.0,
    fps: int = 50,
    num_envs: int = 1,
    out: str | Path | None = None,
    overlay: bool = False,
    clean_obs: bool = False,
    width: int = 960,
    verbose: bool = False,
) -> PlayResult:
    """Roll out the run's actor and write ``<out>/<name>.mp4`` and ``<name>.png`` (see module doc).

    ``seconds * fps`` frames are written, one every ``100 / fps`` policy steps. Episodes end as in
    training (failures, time-out); the time-out is raised to ``seconds`` (or the course time limit) so a
    healthy rollout is not cut, and a failed env restarts at the tile's spawn pad. ``verbose``: warp's
    module-load lines too.
    """
    from deltaloco.config import resolve_device
    from deltaloco.console import set_library_verbosity
    from deltaloco.envs import make_env
    from deltaloco.render import FrameState, LegKinematics, SceneRenderer, VideoWriter, contact_sheet
    from deltaloco.sim import RobotSpec

    if fps not in VALID_FPS:
        raise ValueError(f"fps must divide the {POLICY_RATE_HZ} Hz policy rate; valid: {list(VALID_FPS)}")
    if not 1 <= int(num_envs) <= MAX_ENVS:
        raise ValueError(f"num_envs must be in 1..{MAX_ENVS} (one panel row each), got {num_envs}")
    if not seconds > 0:
        raise ValueError(f"seconds must be > 0, got {seconds}")
    source = load_policy(path)  # before the simulator: a checkpoint that does not load fails in seconds
    cfg = apply_overrides(source.cfg, overrides)
    if OmegaConf.to_container(cfg.map) != OmegaConf.to_container(source.cfg.map):
        raise ValueError(
            "the elevation map is the policy's input and is fixed by the checkpoint; drop the set.map.* overrides"
        )
    terrain, tile, label = _terrain_and_tile(cfg, terrain_type=terrain_type, stage=stage, course=course)
    limit = float(terrain.tiles.time_limit[tile])
    episode = limit if np.isfinite(limit) else max(float(cfg.env.episode_length_s), float(seconds))
    cfg = OmegaConf.merge(cfg, {"env": {"episode_length_s": episode}})
    device = resolve_device(str(cfg.device))
    n = int(num_envs)

    set_library_verbosity(verbose)
    env = make_env(cfg, device, num_envs=n, terrain=terrain)
    env.set_eval_mode(
        True, tiles=torch.full((n,), tile, dtype=torch.long), distance=float(cfg.env.eval_distance)
    )
    actor = source.actor
    policy = DeployablePolicy.from_actor(actor).to(device)
    actor = actor.to(device)
    robot = RobotSpec.from_config(cfg.robot)
    renderer = SceneRenderer(
        heights=terrain.heights,
        steppable=terrain.steppable,
        resolution=terrain.resolution,
        origin=terrain.origin,
        kinematics=LegKinematics(
            asset=robot.asset_path,
            base_body=robot.base_body,
            joint_names=robot.joint_names,
            foot_geoms=robot.foot_geoms,
        ),
        num_envs=n,
        labels=[f"{label} (env {i})" for i in range(n)],
        map_extent=(float(cfg.map.length_x), float(cfg.map.length_y)),
        width=width,
    )
    out_dir = Path(out) if out is not None else source.run_dir / "videos"
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"{label.replace(' ', '-')}-it{source.iteration}-{time.strftime('%Y%m%dT%H%M%S')}"
    video_path, sheet_path = out_dir / f"{stem}.mp4", out_dir / f"{stem}.png"
    stride = POLICY_RATE_HZ // fps
    frames = int(round(seconds * fps))
    keep = set(np.linspace(0, frames - 1, min(SHEET_FRAMES, frames)).round().astype(int).tolist())
    sheet: list[np.ndarray] = []
    resets = torch.zeros(n, dtype=torch.long, device=env.device)
    group = "critic" if clean_obs else actor.obs_groups[0]
    obs = env.get_observations()
    with VideoWriter(video_path, fps=fps) as video, torch.inference_mode():
        for step in range(frames * stride):  # policy steps of the rollout
            x = obs[group]
            actions = policy.act_flat(x)
            if step % stride == 0:
                points = weights = None
                if overlay:
                    points, weights = _overlay(actor, x)
                state = FrameState(
                    time=step / POLICY_RATE_HZ,
                    base_pos=env.base_pos_w.cpu().numpy(),
                    base_quat=env.base_quat_w.cpu().numpy(),
                    joint_pos=env.joint_pos.cpu().numpy(),
                    foot_contact=env.foot_contact.cpu().numpy(),
                    command=env.commands.cpu().numpy(),
                    lin_vel_b=env.base_lin_vel_b.cpu().numpy(),
                    resets=resets.cpu().numpy(),
                    points=points,
                    weights=weights,
                )
                image = renderer.render(state)
                video.write(image)
                if step // stride in keep:
                    sheet.append(image)
            obs, _, done, _ = env.step(actions)
            resets += done.long()
        travel = env.forward_travel.cpu().tolist()
    contact_sheet(sheet, sheet_path)
    return PlayResult(video_path, sheet_path, video.frames, fps, resets.cpu().tolist(), travel)


def _overlay(actor, x: torch.Tensor) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Final-layer sampling points ``(n, P, 2)`` [m] and attention ``(n, P)`` (DELTA), or the map cells
    and their head-mean attention (AME); ``(None, None)`` for encoders without attention."""
    _, info = actor.encode_with_info(x)
    if "sampling_locations" in info:
        loc, att = info["sampling_locations"][:, -1], info["attention"][:, -1]  # (n, N_h, K, 2), (n, N_h, K)
        return loc.flatten(1, 2).cpu().numpy(), att.flatten(1).cpu().numpy()
    if "attention" in info and info["attention"].dim() == 3:
        rows, cols = actor.map_rows, actor.map_cols
        gx = torch.linspace(-actor.map_length_x / 2, actor.map_length_x / 2, rows)
        gy = torch.linspace(-actor.map_length_y / 2, actor.map_length_y / 2, cols)
        cells = torch.stack(torch.meshgrid(gx, gy, indexing="ij"), -1).reshape(1, -1, 2)
        att = info["attention"].mean(1)
        return cells.expand(att.shape[0], -1, -1).numpy(), att.cpu().numpy()
    return None, None


PROG = "python -m deltaloco.play"


def _play(cfg: DictConfig) -> None:
    result = play(
        cfg.run,
        overrides=run_overrides(cfg.set),
        terrain_type=cfg.type,
        stage=cfg.stage,
        course=cfg.course,
        seconds=float(cfg.seconds),
        fps=int(cfg.fps),
        num_envs=int(cfg.num_envs),
        out=cfg.out,
        overlay=bool(cfg.overlay),
        clean_obs=bool(cfg.clean_obs),
        width=int(cfg.width),
        verbose=bool(cfg.verbose),
    )
    print(f"[deltaloco.play] {result.frames} frames at {result.fps} fps -> {result.video}")
    print(f"[deltaloco.play] contact sheet -> {result.sheet}")
    print(f"[deltaloco.play] resets per env {result.resets}, forward travel [m] {result.forward_travel}")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m deltaloco.play run=... [key=value ...]`` (conf/play.yaml)."""
    return run_tool(PROG, "play", _play, argv, doc=__doc__)


if __name__ == "__main__":
    sys.exit(main())
