"""The command lines that take config overrides: one Hydra root config each, one way to report bad input.

Every such tool (``python -m deltaloco.evaluate``, ``export``, ``play``, ``tables``; ``train`` through
``hydra.main``) reads ``key=value`` overrides of its root config ``conf/<tool>.yaml``, composed by Hydra's
compose API, so the syntax is Hydra's everywhere (``suites=[training]``, ``+key=value``, group swaps).
A tool that acts on a trained run has a ``set`` node: ``set.<key>=<value>`` overrides the run's stored
``config.yaml`` for that command (``set.env.episode_length_s=1.0``, ``set.terrain=fine``); the run's
keys are not known when the tool's config is composed, so :func:`compose_tool` adds them (``++set.``).

Bad input (an unknown key, a malformed override, a missing ``run=``, a value the tool refuses) is one line,
``python -m deltaloco.<tool>: error: <message>``, and exit status 2, before any simulator is built
(:func:`run_tool`, :func:`usage_exit`).
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

from omegaconf import DictConfig, OmegaConf

from deltaloco.config import UsageError, conf_dir, flatten

RUN_OVERRIDES = "set"
"""The node of a tool's root config that holds overrides of the run's stored config."""


def _key(override: str) -> tuple[str, str]:
    """(``+``/``++``/``~`` prefix, dotted key) of a command-line override."""
    head = override.split("=", 1)[0]
    key = head.lstrip("+~")
    return head[: len(head) - len(key)], key


def _open_node_overrides(overrides: Sequence[str]) -> list[str]:
    """``set.<key>=<value>`` -> ``++set.<key>=<value>`` (the node starts empty: every key in it is new)."""
    out = []
    for o in overrides:
        prefix, key = _key(o)
        out.append(f"++{o}" if not prefix and key.startswith(RUN_OVERRIDES + ".") else o)
    return out


def _one_line(err: BaseException) -> str:
    return " ".join(line.strip() for line in str(err).strip().splitlines() if line.strip())


def _unknown_key(base: DictConfig, key: str) -> str:
    """``unknown key 'a.b'; valid keys of a: ...`` for an override Hydra could not apply."""
    parts = key.split(".")
    node: Any = base
    depth = 0
    for part in parts[:-1]:
        if not isinstance(node, DictConfig) or part not in node:
            break
        node, depth = node[part], depth + 1
    where = ".".join(parts[:depth])
    valid = sorted(str(k) for k in node.keys()) if isinstance(node, DictConfig) else []
    scope = f" of {where}" if where else ""
    return f"unknown key {key!r}; valid keys{scope}: {', '.join(valid)}"


def compose_tool(config_name: str, overrides: Sequence[str] = ()) -> DictConfig:
    """``conf/<config_name>.yaml`` composed with command-line ``overrides`` (Hydra's compose API).

    Raises:
        UsageError: a malformed override, an unknown key (the valid keys named), an unknown group option,
            or a required value (``???``, such as ``run``) not given.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException

    overrides = _open_node_overrides(overrides)
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            try:
                cfg = compose(config_name=config_name, overrides=list(overrides))
            except HydraException as err:
                message = _one_line(err)
                unknown = re.match(r"Could not override '([^']+)'", message)
                if unknown:
                    message = _unknown_key(compose(config_name=config_name), unknown.group(1))
                raise UsageError(message) from None
    finally:
        GlobalHydra.instance().clear()
    unset = OmegaConf.missing_keys(cfg)
    top = [str(k) for k in cfg.keys()]
    missing = [k for k in top if k in unset] + sorted(k for k in unset if k not in top)
    if missing:
        raise UsageError("missing required " + ", ".join(f"{k}=<value>" for k in missing))
    return cfg


def run_overrides(node: Any) -> list[str]:
    """The ``set`` node as ``key=value`` dot-list strings (values as YAML/JSON), in the order given."""
    if node is None:
        return []
    items = flatten(OmegaConf.to_container(node, resolve=True))
    return [
        f"{k}={v if isinstance(v, str) else json.dumps(v, separators=(',', ':'))}" for k, v in items.items()
    ]


def usage_exit(prog: str, err: BaseException) -> SystemExit:
    """Print ``<prog>: error: <one line>`` to stderr; the ``SystemExit(2)`` to raise."""
    print(f"{prog}: error: {_one_line(err)}", file=sys.stderr, flush=True)
    return SystemExit(2)


def run_tool(
    prog: str,
    config_name: str,
    task: Callable[[DictConfig], int | None],
    argv: Sequence[str] | None = None,
    *,
    doc: str | None = None,
) -> int:
    """``main()`` of a tool: compose ``conf/<config_name>.yaml`` with ``argv`` and run ``task(cfg)``.

    ``-h``/``--help`` prints ``doc`` and the root config file (its keys, defaults and comments). Bad input (UsageError, or the ValueError /
    FileNotFoundError of a bad value or path) prints one line and returns 2; Ctrl-C returns 130.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if any(a in ("-h", "--help") for a in argv):
            text = (conf_dir() / f"{config_name}.yaml").read_text(encoding="utf-8")
            print(f"usage: {prog} [key=value ...]\n\n{(doc or '').strip()}\n\nconf/{config_name}.yaml:\n")
            print(text.rstrip())
            return 0
        rc = task(compose_tool(config_name, argv))
        return int(rc or 0)
    except (UsageError, FileNotFoundError, ValueError) as err:
        return int(usage_exit(prog, err).code)  # type: ignore[arg-type]
    except KeyboardInterrupt:
        return 130
