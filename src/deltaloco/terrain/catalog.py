"""Turning a terrain config's generator entries into callables, with the checks that give clear errors.

Each entry of ``cfg.generators`` (training types) and ``cfg.eval_generators`` (evaluation-only elements)
is a Hydra node with a ``_target_`` naming a generator function plus its keyword parameters; it is
instantiated as a partial, so the generator is chosen by the config and never by an if/elif on its name.
"""

from __future__ import annotations

import functools
import inspect
import zlib
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from deltaloco.terrain.tile import Tile

Generator = Callable[..., Tile]
_CALL_ARGS = ("stage", "rng", "spec")

HELDOUT_SEED_OFFSET = 1_000_000
"""Terrain seeds from here on are held-out evaluation layouts (evaluation seed ``e`` -> ``OFFSET + e``); the
training grid refuses them, so no evaluation tile is a tile any run trained on (docs/evaluation.md)."""


def load_generators(
    entries: Mapping[str, Any] | DictConfig, *, what: str = "generators"
) -> dict[str, Generator]:
    """Instantiate every entry as a partial ``f(stage, rng, *, spec) -> Tile``.

    Raises:
        ValueError: an entry has no ``_target_``, passes a parameter its generator does not take, or
            misses one it needs; the message names the accepted parameters.
    """
    from hydra.utils import instantiate

    out: dict[str, Generator] = {}
    for name, node in entries.items():  # once per terrain type at build time, not a hot path
        if not isinstance(node, Mapping | DictConfig) or "_target_" not in node:
            raise ValueError(
                f"terrain {what}.{name} needs a _target_ naming its generator function, got {node!r}"
            )
        gen = instantiate(node, _partial_=True, _convert_="all")
        out[str(name)] = with_params(gen, {}, label=f"{what}.{name}")
    return out


def with_params(gen: Generator, params: Mapping[str, Any], *, label: str) -> Generator:
    """``gen`` with some keyword parameters replaced (course segments), checked against its signature."""
    if not isinstance(gen, functools.partial):
        raise ValueError(f"{label}: expected a partial generator, got {gen!r}")
    params = OmegaConf.to_container(params, resolve=True) if isinstance(params, DictConfig) else dict(params)
    merged = functools.partial(gen.func, **{**gen.keywords, **params})
    sig = inspect.signature(gen.func)
    accepted = sorted(p for p in sig.parameters if p not in _CALL_ARGS)
    unknown = sorted(set(merged.keywords) - set(accepted))
    if unknown:
        raise ValueError(f"{label}: unknown parameter(s) {unknown}; {gen.func.__name__} accepts {accepted}")
    missing = sorted(
        p.name
        for p in sig.parameters.values()
        if p.name not in _CALL_ARGS and p.default is inspect.Parameter.empty and p.name not in merged.keywords
    )
    if missing:
        raise ValueError(f"{label}: missing parameter(s) {missing}; {gen.func.__name__} accepts {accepted}")
    return merged


def pick(generators: Mapping[str, Generator], name: str, *, what: str = "terrain type") -> Generator:
    """``generators[name]`` or a ValueError listing the valid names."""
    if name not in generators:
        raise ValueError(f"unknown {what} {name!r}; valid: {sorted(generators)}")
    return generators[name]


def tile_rng(seed: int, name: str, *keys: int) -> np.random.Generator:
    """Independent, reproducible stream per tile: depends on the seed, the type name and integer keys
    (stage, column, ...), so adding a column or a type leaves every other tile unchanged."""
    return np.random.default_rng(
        np.random.SeedSequence(int(seed), spawn_key=(zlib.crc32(name.encode()), *keys))
    )
