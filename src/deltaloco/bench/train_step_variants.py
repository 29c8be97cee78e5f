"""Variants of ``python -m deltaloco.bench train-step``: named sets of config overrides, applied to the
composed config of one encoder x map (:func:`variant_config`)."""

from __future__ import annotations

import inspect
import re
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf

from deltaloco.config import ENCODER_EXECUTION_KEYS, compose
from deltaloco.obs_layout import MapSpec

VARIANTS: dict[str, tuple[str, ...]] = {
    "reference": (
        "train.runner.algorithm.batch_buffers=false",
        "train.runner.algorithm.joint_encoder_pass=false",
        *(f"encoder.{key}=reference" for key in ENCODER_EXECUTION_KEYS),
    ),
    "lean": (),
    "compiled": ("train.compile=default",),
    "graphs": ("train.compile=reduce-overhead",),
    "compiled_model": ("train.compile=default", "train.compile_scope=model"),
    "graphs_model": ("train.compile=reduce-overhead", "train.compile_scope=model"),
    "compiled_whole": ("+train.runner.torch_compile_mode=default",),
    "fused": ("encoder.sampler=fused",),
    "folded": ("encoder.attention=folded",),
    "fused_adam": ("+train.runner.algorithm.optimizer_impl=fused",),
    "bf16": ("+train.runner.algorithm.use_mixed_precision=true",),
    "tf32": ("train.matmul_precision=high",),
    "fixed_lr": ("train.runner.algorithm.schedule=fixed",),
}
"""Named variants: config overrides. ``reference`` is the update as it was before the speed options
(per-field batch copies, two encoder calls, every encoder execution option at ``reference``: an encoder
without such an option runs unchanged); ``lean`` the defaults (DELTA's ``sampler=auto``: fused on cuda); the others add one option to the
defaults: ``compiled_whole`` is rsl-rl's own ``torch_compile_mode`` (``torch.compile`` of the whole actor
and critic modules; rsl-rl refuses the CUDA-graph modes for it), ``fixed_lr`` changes the maths (a
diagnostic for the cost of rsl-rl's adaptive-KL sync); ``fused`` is DELTA's sampler, ``folded`` AME's
attention (AME's fused attention: ``label:encoder.attention=fused``)."""


class BenchError(ValueError):
    """A bad command line: one line naming the argument and what is valid."""


@dataclass
class Variant:
    """``label``: its name in the tables; ``overrides``: ``key=value`` strings; ``encoders`` and ``maps``:
    the encoders and map sizes it applies to (None: all)."""

    label: str
    overrides: tuple[str, ...]
    encoders: tuple[str, ...] | None = None
    maps: tuple[str, ...] | None = None


def parse_variant(spec: str) -> Variant:
    """``name``, ``a+b`` (the union of named variants), ``label:item,item`` (items: names or ``key=value``),
    each optionally followed by ``@item,item`` naming the encoders and/or map sizes (``RxC``) it is for."""
    text, _, only = spec.partition("@")
    scope = [e for e in only.split(",") if e]
    maps = tuple(e for e in scope if re.fullmatch(r"\d+x\d+", e)) or None
    encoders = tuple(e for e in scope if not re.fullmatch(r"\d+x\d+", e)) or None
    label, colon, body = text.partition(":")
    items = body.split(",") if colon else text.split("+")
    if not colon:
        label = text
    overrides: list[str] = []
    for item in (i.strip() for i in items if i.strip()):
        if "=" in item:
            overrides.append(item)
        elif item in VARIANTS:
            overrides.extend(VARIANTS[item])
        else:
            raise BenchError(
                f"--variants {spec!r}: unknown variant {item!r}; valid names: {sorted(VARIANTS)} "
                "(or label:key=value,...)"
            )
    if not label:
        raise BenchError(f"--variants {spec!r}: empty label")
    return Variant(label, tuple(overrides), encoders, maps)


def _parsed(override: str) -> tuple[str, Any, bool]:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_override(override)
    except Exception as err:  # noqa: BLE001 - Hydra's grammar errors come in several types
        raise BenchError(f"override {override!r} is not key=value: {err}") from None
    return parsed.key_or_group, parsed.value(), parsed.is_add() or parsed.is_force_add()


def constructor_keys(target: str) -> set[str] | None:
    """Keyword names ``target``'s constructor takes (None: it takes any)."""
    import hydra.utils

    params = inspect.signature(hydra.utils.get_class(target)).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return None
    return {p.name for p in params}


def variant_config(
    encoder: str, spec: MapSpec, device: str, variant: Variant
) -> tuple[DictConfig | None, str]:
    """The composed config of one cell (None and the reason where the variant does not apply)."""
    if variant.encoders is not None and encoder not in variant.encoders:
        return None, f"n/a: {variant.label} is for {', '.join(variant.encoders)}"
    if variant.maps is not None and spec.tag not in variant.maps:
        return None, f"n/a: {variant.label} is for {', '.join(variant.maps)}"
    cfg = compose(
        [f"encoder={encoder}", f"map.rows={spec.rows}", f"map.cols={spec.cols}", f"device={device}"]
    )
    OmegaConf.set_struct(cfg, False)
    takes = constructor_keys(str(cfg.encoder._target_))
    for override in variant.overrides:
        key, value, add = _parsed(override)
        if key.startswith("encoder."):
            name = key.split(".", 1)[1].split(".")[0]
            if takes is not None and name not in takes:
                if name in ENCODER_EXECUTION_KEYS and value == "reference":
                    continue  # the reference of an option the encoder does not have: itself
                return None, f"n/a: {cfg.encoder._target_.rsplit('.', 1)[-1]} takes no {name!r}"
        elif OmegaConf.select(cfg, key, default=_MISSING) is _MISSING and not add:
            parent = key.rsplit(".", 1)[0] if "." in key else ""
            node = OmegaConf.select(cfg, parent) if parent else cfg
            valid = sorted(node.keys()) if isinstance(node, DictConfig) else []
            raise BenchError(
                f"variant {variant.label!r}: unknown config key {key!r}; valid keys under {parent or 'the root'!r}: "
                f"{valid} (prefix + to add a key rsl-rl takes)"
            )
        OmegaConf.update(cfg, key, value, merge=False, force_add=True)
    return cfg, ""


_MISSING = object()
