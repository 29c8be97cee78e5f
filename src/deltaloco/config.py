"""Where the Hydra config tree lives and how to compose it outside of ``hydra.main``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

_REPO_CONF = Path(__file__).resolve().parents[2] / "conf"


class UsageError(ValueError):
    """A value given on the command line (or in a composed config) that cannot be used; the message
    names it and what is valid. A single ``python -m deltaloco.train`` run prints it as
    ``python -m deltaloco.train: error: <message>`` and exits with status 2, without a traceback."""


def conf_dir() -> Path:
    """Absolute path of the ``conf/`` tree (repository root; the package is installed editable)."""
    if not (_REPO_CONF / "config.yaml").is_file():
        raise FileNotFoundError(
            f"deltaloco's config tree was not found at {_REPO_CONF}. Install the package from a checkout "
            "with `pip install -e .` so that conf/ sits beside src/."
        )
    return _REPO_CONF


def load_eval_config(overrides: Sequence[str] = ()) -> DictConfig:
    """The evaluation protocol: the ``evaluate`` node of ``conf/evaluate.yaml`` (``conf/evaluate/default.yaml``
    through its defaults list), composed by Hydra with overrides of that node (``layouts=training``,
    ``suites.attention.field_start=0.5``; ``+``/``~`` prefixes as Hydra's)."""
    from hydra.errors import HydraException

    lines = []
    for o in overrides:
        key = o.lstrip("+~")
        lines.append(f"{o[: len(o) - len(key)]}evaluate.{key}")
    try:
        return compose(lines, config_name="evaluate").evaluate
    except HydraException as err:
        raise UsageError(" ".join(str(err).split())) from None


def rsl_rl_config(cfg: DictConfig) -> dict[str, Any]:
    """The rsl-rl runner dict of a training config: ``train.runner`` plus the logger, resolved into plain
    containers and deep-copied (rsl-rl pops keys out of what it is given)."""
    import copy

    train_cfg = OmegaConf.to_container(cfg.train.runner, resolve=True)
    train_cfg["logger"] = OmegaConf.to_container(cfg.logger, resolve=True)  # type: ignore[index]
    return copy.deepcopy(train_cfg)  # type: ignore[return-value]


def group_options(group: str) -> list[str]:
    """Names of the options of a config group, e.g. ``group_options("encoder") -> ["ame", "delta", ...]``."""
    return sorted(p.stem for p in (conf_dir() / group).glob("*.yaml"))


def compose(overrides: Sequence[str] = (), config_name: str = "config") -> DictConfig:
    """Compose the config tree with Hydra's compose API (for tests, notebooks and tools)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides))


def _by_device(device: str, cuda_value, cpu_value):  # noqa: ANN001, ANN202 - any config value
    """``${by_device:${device},A,B}``: ``A`` where ``device`` resolves to cuda, else ``B`` (device-dependent
    defaults such as the iteration budget, fixed when the config is resolved and saved with a run)."""
    return cuda_value if resolve_device(str(device)).startswith("cuda") else cpu_value


if not OmegaConf.has_resolver("by_device"):
    OmegaConf.register_new_resolver("by_device", _by_device)


def resolve_device(device: str) -> str:
    """Map ``"auto"`` to ``"cuda"`` when a GPU is visible, else ``"cpu"``; pass anything else through."""
    if device != "auto":
        return device
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def usable_device(device: str, *, cuda_devices: int | None = None) -> str:
    """:func:`resolve_device`, checked: a torch device of kind cpu or cuda that this machine has.

    Args:
        device: ``cfg.device`` (``auto``, ``cpu``, ``cuda``, ``cuda:<i>``).
        cuda_devices: visible CUDA devices (default ``torch.cuda.device_count()``).

    Raises:
        UsageError: not a torch device, another kind (``mps``...), or cuda without a visible CUDA device.
    """
    import torch

    resolved = resolve_device(device)
    valid = "valid: auto, cpu, cuda, cuda:<i>"
    try:
        parsed = torch.device(resolved)
    except RuntimeError:
        raise UsageError(f"device={device!r} is not a torch device; {valid}") from None
    kind = parsed.type
    if kind not in ("cpu", "cuda"):
        raise UsageError(f"device={device!r}: deltaloco trains on cpu or cuda; {valid}")
    count = torch.cuda.device_count() if cuda_devices is None else cuda_devices
    if kind == "cuda" and count == 0:
        raise UsageError(f"device={device!r} but no CUDA device is visible; valid here: auto, cpu")
    if kind == "cuda" and parsed.index is not None and parsed.index >= count:
        raise UsageError(
            f"device={device!r} but {count} CUDA device(s) are visible; valid: cuda:0..cuda:{count - 1}"
        )
    return resolved


def under(key: str, prefixes: Sequence[str]) -> bool:
    """Whether dotted ``key`` is one of ``prefixes`` or below one (``"a.b"`` is under ``"a"``)."""
    return any(key == p or key.startswith(p + ".") for p in prefixes)


def flatten(node: Any, prefix: str = "") -> dict[str, Any]:
    """A nested container (``OmegaConf.to_container``) as ``{"a.b.c": leaf}``."""
    if isinstance(node, dict):
        out: dict[str, Any] = {}
        for k, v in node.items():
            out.update(flatten(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: node}


ENCODER_NODES = ("encoder", "train.runner.actor.encoder_cfg", "train.runner.critic.encoder_cfg")
"""Where a composed run config holds the encoder's options."""

ENCODER_EXECUTION_KEYS = ("sampler", "attention")
"""Encoder options that choose how an encoder computes, not what (DELTA's ``sampler``: ``reference``,
``fused`` or ``auto``; AME's ``attention``: ``reference``, ``fused`` or ``folded``; the computation paths
of each in :data:`deltaloco.models.EXECUTION_OPTIONS`; same parameters, checkpoints and function): they
never tell two ``conf/encoder`` options apart, and a resumed run takes them from the resuming command."""


def resolve_execution(value: str, device: object) -> str:
    """An execution option's value on ``device`` (a ``torch.device`` or its name): ``auto`` is ``fused`` on
    cuda and ``reference`` elsewhere; any other value is returned unchanged."""
    if value != "auto":
        return value
    return "fused" if str(device).startswith("cuda") else "reference"


INVOCATION_KEYS = (
    "resume",
    "device",
    "logger",
    "train.if_exists",
    "train.max_wall_s",
    "train.print_every",
    "train.verbose",
    "train.compile",
    "train.compile_scope",
    "train.runner.algorithm.batch_buffers",
    "train.runner.algorithm.joint_encoder_pass",
    "env.cuda_graph",
    "env.fused_kernels",  # warp kernels or their torch reference for the maps and substep state: same numbers
    # the encoder's execution options, also in the copies of its config the runner's models hold
    *(f"{node}.{key}" for node in ENCODER_NODES for key in ENCODER_EXECUTION_KEYS),
    "train.runs_dir",
    "train.run_name",
)
"""Config keys (and key prefixes) that belong to one invocation, not to the run: they may differ between
the stored ``config.yaml`` and a re-run of the same job without making it a different experiment (the
speed options of the update among them: the same maths, to float rounding; docs/training.md)."""

ENCODER_DISPLAY_KEYS = ("label",)
"""Keys of a ``conf/encoder`` option that say how it is shown (``label``: its row name in the tables and
figures), not how it is built: :func:`deltaloco.models.common.instantiate_encoder` leaves them out."""

DISPLAY_KEYS = tuple(f"{node}.{key}" for node in ENCODER_NODES for key in ENCODER_DISPLAY_KEYS)
"""Where :data:`ENCODER_DISPLAY_KEYS` sit in a composed config. Runs made before an option had its label
lack them, so configs are compared without them (:data:`NOT_THE_EXPERIMENT`)."""

NOT_THE_EXPERIMENT = (*INVOCATION_KEYS, *DISPLAY_KEYS)
"""Keys ignored when two run configs are compared to decide whether they are the same experiment."""
