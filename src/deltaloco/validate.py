"""Compose-time checks of a training config: the values the simulator, the runner and the encoder need,
checked in about a second, before any simulator is built or anything is written. A key the config does
not have (a run stored before it existed) is not checked.

:func:`check_train_config` raises :class:`~deltaloco.config.UsageError` with one line naming the key, the
value and what is allowed (``python -m deltaloco.train`` prints it and exits with status 2). The
encoder's own constructor checks the map against its patch bounds: it is built once here, on the CPU,
with the run's map (a few ms; no simulator, no checkpoint).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig, OmegaConf

from deltaloco.config import UsageError

_MISSING = object()


def _value(cfg: DictConfig, key: str) -> Any:
    try:
        return OmegaConf.select(cfg, key, default=_MISSING, throw_on_missing=True)
    except Exception as err:  # noqa: BLE001 - a missing (???) or unresolvable value
        raise UsageError(f"{key}: cannot be read ({err})") from None


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_int(cfg: DictConfig, key: str, *, minimum: int, nullable: bool = False, note: str = "") -> None:
    """``key`` holds an int >= ``minimum`` (or null when ``nullable``)."""
    value = _value(cfg, key)
    if value is _MISSING or (value is None and nullable):
        return
    if not _is_int(value) or value < minimum:
        allowed = f"an int >= {minimum}" + (" or null" if nullable else "")
        raise UsageError(f"{key}={value!r}: must be {allowed}{note}")


def check_positive(
    cfg: DictConfig, key: str, *, nullable: bool = False, unit: str = "", zero: bool = False
) -> None:
    """``key`` holds a number > 0 (>= 0 when ``zero``; or null when ``nullable``)."""
    value = _value(cfg, key)
    if value is _MISSING or (value is None and nullable):
        return
    if not _is_number(value) or not (value >= 0 if zero else value > 0):
        allowed = f"a number {'>=' if zero else '>'} 0{unit}" + (" or null" if nullable else "")
        raise UsageError(f"{key}={value!r}: must be {allowed}")


def check_choice(cfg: DictConfig, key: str, valid: tuple, *, nullable: bool = False) -> None:
    value = _value(cfg, key)
    if value is _MISSING or (value is None and nullable):
        return
    if value not in valid:
        names = ", ".join(map(str, valid)) + (", null" if nullable else "")
        raise UsageError(f"{key}={value!r}: valid values: {names}")


def check_encoder_fits_map(cfg: DictConfig, choice: str | None = None) -> None:
    """Build the encoder once with the run's map (CPU); its constructor checks the patch bounds."""
    from deltaloco.models.common import instantiate_encoder
    from deltaloco.obs_layout import MapSpec

    m = cfg.map
    try:
        instantiate_encoder(cfg.encoder, MapSpec.from_config(m))
    except Exception as err:  # noqa: BLE001 - Hydra wraps the constructor's ValueError
        cause = err.__cause__ or err
        name = choice or str(cfg.encoder.get("_target_", "?")).rsplit(".", 1)[-1]
        raise UsageError(
            f"encoder={name} cannot take map.rows={m.rows} map.cols={m.cols} map.length_x={m.length_x} "
            f"map.length_y={m.length_y}: {str(cause).strip().splitlines()[0]}"
        ) from None


def check_logger(cfg: DictConfig) -> None:
    """The log writer's package is installed (wandb is optional) and its options are valid."""
    target = str(_value(cfg, "logger.class_name"))
    if target.endswith(":WandbWriter"):
        if importlib.util.find_spec("wandb") is None:
            raise UsageError(
                "logger=wandb needs the wandb package: pip install wandb (or logger=tensorboard)"
            )
        check_choice(cfg, "logger.mode", ("auto", "online", "offline"))
    if target == "tensorboard" and importlib.util.find_spec("tensorboard") is None:
        raise UsageError("logger=tensorboard needs the tensorboard package: pip install tensorboard")


def check_train_config(cfg: DictConfig, *, choices: Mapping[str, str] | None = None) -> None:
    """Every value :func:`deltaloco.train.train` needs before it builds anything (see module docstring).

    Args:
        cfg: the composed config (a resumed run's stored one).
        choices: Hydra's config-group choices (to name the encoder option in a message).

    Raises:
        UsageError: the first bad value (one line: key, value, what is allowed).
    """
    from deltaloco.envs.locomotion_env import GRAPH_MODES
    from deltaloco.models.ame import ATTENTIONS
    from deltaloco.models.delta import SAMPLER_CHOICES
    from deltaloco.models.terrain_model import COMPILE_MODES, COMPILE_SCOPES

    check_int(cfg, "seed", minimum=0)
    check_int(
        cfg, "env.num_envs", minimum=1, nullable=True, note=" (null: env.num_envs_cpu / env.num_envs_cuda)"
    )
    check_int(cfg, "env.num_envs_cpu", minimum=1)
    check_int(cfg, "env.num_envs_cuda", minimum=1)
    check_positive(cfg, "env.policy_dt", unit=" [s]")
    check_int(cfg, "env.substeps", minimum=1)
    check_positive(cfg, "env.episode_length_s", unit=" [s]")
    check_choice(cfg, "env.cuda_graph", GRAPH_MODES)
    check_int(cfg, "map.rows", minimum=2)
    check_int(cfg, "map.cols", minimum=2)
    check_positive(cfg, "map.length_x", unit=" [m]")
    check_positive(cfg, "map.length_y", unit=" [m]")
    # the encoders' execution options (how, not what, they compute; deltaloco.config.ENCODER_EXECUTION_KEYS)
    check_choice(cfg, "encoder.sampler", SAMPLER_CHOICES, nullable=True)
    check_choice(cfg, "encoder.attention", tuple(ATTENTIONS), nullable=True)
    check_encoder_fits_map(cfg, (choices or {}).get("encoder"))
    check_int(cfg, "train.max_iterations", minimum=1)
    check_int(cfg, "train.eval_interval", minimum=1)
    check_int(cfg, "train.print_every", minimum=1)
    check_positive(cfg, "train.max_wall_s", nullable=True, unit=" [s]", zero=True)  # 0: one iteration
    check_choice(cfg, "train.compile", COMPILE_MODES, nullable=True)
    check_choice(cfg, "train.compile_scope", COMPILE_SCOPES)
    check_choice(cfg, "train.matmul_precision", ("highest", "high", "medium"))
    check_int(cfg, "train.runner.num_steps_per_env", minimum=1)
    check_int(cfg, "train.runner.save_interval", minimum=1)
    check_int(cfg, "train.runner.algorithm.num_learning_epochs", minimum=1)
    check_int(cfg, "train.runner.algorithm.num_mini_batches", minimum=1)
    check_logger(cfg)
