"""The rsl-rl VecEnv and its parts: observations, commands, rewards, terminations (see docs/environment.md).

``make_env(cfg, device)`` builds everything from the composed Hydra config (groups ``env``, ``reward``,
``map``, ``terrain``, ``curriculum``, ``robot``).
"""

from __future__ import annotations

from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from deltaloco.envs.commands import CommandSampler
from deltaloco.envs.locomotion_env import LocomotionEnv, Stage10Evaluator, evaluate_stage10
from deltaloco.envs.observations import NonFiniteObservationError, ProprioNoise, check_finite
from deltaloco.envs.rewards import RewardManager
from deltaloco.envs.terminations import TerminationManager

__all__ = [
    "CommandSampler",
    "LocomotionEnv",
    "NonFiniteObservationError",
    "ProprioNoise",
    "RewardManager",
    "Stage10Evaluator",
    "TerminationManager",
    "check_finite",
    "default_num_envs",
    "evaluate_stage10",
    "make_env",
]


def default_num_envs(env_cfg: Any, device: str) -> int:
    """``env.num_envs`` if set, else ``num_envs_cuda`` on a cuda device and ``num_envs_cpu`` otherwise."""
    if env_cfg.get("num_envs") is not None:
        return int(env_cfg.num_envs)
    return int(env_cfg.num_envs_cuda if str(device).startswith("cuda") else env_cfg.num_envs_cpu)


def _robot_cfg(cfg: DictConfig) -> Any:
    if "robot" in cfg:
        return cfg.robot
    from deltaloco.config import conf_dir

    # conf/config.yaml has no robot group yet: fall back to the bundled robot.
    return OmegaConf.load(conf_dir() / "robot" / "raibo_like.yaml")


def make_env(
    cfg: DictConfig,
    device: str,
    *,
    num_envs: int | None = None,
    terrain: Any = None,
    cuda_graph: str | None = None,
) -> LocomotionEnv:
    """Build the :class:`LocomotionEnv` of a composed config on ``device``.

    Args:
        cfg: the composed root config.
        device: ``"cpu"`` or ``"cuda[:k]"``.
        num_envs: overrides :func:`default_num_envs`.
        terrain: a prebuilt ``TerrainMap`` (default: ``build_training_grid(cfg.terrain, seed=cfg.seed)``).
        cuda_graph: overrides ``env.cuda_graph`` (how the step is executed, not what it computes: a resumed
            run takes the resuming command's).
    """
    import hydra.utils

    from deltaloco.maps import ElevationMapSampler, MapNoise
    from deltaloco.maps.fused import FusedMapSampler
    from deltaloco.sim import QuadrupedSim, RobotSpec
    from deltaloco.terrain import HeightQuery, build_training_grid

    e = cfg.env
    n = int(num_envs) if num_envs is not None else default_num_envs(e, device)
    if terrain is None:
        terrain = build_training_grid(cfg.terrain, seed=int(cfg.seed))
    robot = RobotSpec.from_config(_robot_cfg(cfg))
    physics_dt = float(e.policy_dt) / int(e.substeps)
    spawn = terrain.tiles.spawn_xy[[0] * n]
    sim = QuadrupedSim(
        robot=robot,
        heights=terrain.heights,
        resolution=terrain.resolution,
        origin=terrain.origin,
        num_envs=n,
        device=device,
        sim_dt=physics_dt,
        spawn_xy=spawn,
        # runs made before env.solver existed keep the defaults it was introduced with
        **(OmegaConf.to_container(e.solver, resolve=True) if e.get("solver") is not None else {}),
    )
    curriculum = hydra.utils.instantiate(
        cfg.curriculum, num_envs=n, terrain_types=list(terrain.type_names), device=device
    )
    container = OmegaConf.to_container(e, resolve=True)
    reward_cfg = OmegaConf.to_container(cfg.reward, resolve=True)
    m = cfg.map
    map_sampler = ElevationMapSampler(
        rows=int(m.rows),
        cols=int(m.cols),
        length_x=float(m.length_x),
        length_y=float(m.length_y),
        full_orientation=bool(e.full_orientation),
        device=device,
    )
    map_noise = MapNoise(num_envs=n, device=device, **container["map_noise"])
    # how the maps and the substep state are computed, not what: runs made before the option use the kernels
    fused = bool(e.get("fused_kernels", True))
    fused_map = None
    if fused:
        fused_map = FusedMapSampler(
            sampler=map_sampler,
            noise=map_noise,
            heights=torch.from_numpy(terrain.heights.copy()),
            resolution=float(terrain.resolution),
            origin=terrain.origin,
        )
    return LocomotionEnv(
        sim=sim,
        terrain=terrain,
        height_query=HeightQuery.from_terrain(terrain, device=device),
        curriculum=curriculum,
        rewards=RewardManager(
            positive=reward_cfg["positive"],
            negative=reward_cfg["negative"],
            negative_scale=float(reward_cfg["negative_scale"]),
            failure_penalty=float(reward_cfg["failure_penalty"]),
            num_envs=n,
            device=device,
            fused=fused,
        ),
        terminations=TerminationManager(failures=container["terminations"], num_envs=n, device=device),
        commands=CommandSampler(num_envs=n, device=device, **container["commands"]),
        map_sampler=map_sampler,
        map_noise=map_noise,
        fused_map=fused_map,
        fused_state=fused,
        proprio_noise=ProprioNoise(scales=container["proprio_noise"], device=device),
        q_nom=torch.tensor(robot.q_nom, dtype=torch.float32),
        action_scale=float(e.action_scale),
        action_clip=float(e.action_clip),
        policy_dt=float(e.policy_dt),
        substeps=int(e.substeps),
        episode_length_s=float(e.episode_length_s),
        joint_friction=tuple(e.randomization.joint_friction),
        foot_friction=tuple(e.randomization.foot_friction),
        eval_commands=container["eval_commands"],
        spawn_height=float(robot.nominal_base_height) + float(e.spawn_clearance),
        nan_check_interval=int(e.nan_check_interval),
        debug=bool(e.debug),
        cuda_graph=e.cuda_graph if cuda_graph is None else cuda_graph,  # old run configs stored a bool
        cuda_graph_warmup=int(e.cuda_graph_warmup),
        cfg=container,
        device=device,
    )
