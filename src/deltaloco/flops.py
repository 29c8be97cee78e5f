"""Encoder FLOPs per forward pass, counted by torch on a real batch-1 forward.

``python -m deltaloco.flops [--map RxC ...] [--format table|json]`` prints every encoder of
``conf/encoder`` at the ``std`` and ``high`` maps (plus each ``--map``) with the paper's value (Table III)
beside it where there is one. Following the paper, only matrix products count (linear layers, bmm,
convolutions; two FLOPs per multiply-accumulate): ``torch.utils.flop_counter.FlopCounterMode`` counts
exactly those, and nothing for nonlinearities, normalisation or bilinear sampling.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence

import torch
from omegaconf import DictConfig
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from deltaloco.config import compose, group_options
from deltaloco.models.common import instantiate_encoder
from deltaloco.models.terrain_model import export_copy
from deltaloco.obs_layout import PROPRIO_DIM, MapSpec

PAPER_MFLOPS: dict[tuple[str, str], float] = {
    ("ame", "26x16"): 27.570,
    ("delta", "26x16"): 4.496,
    ("ame", "41x25"): 67.910,
    ("delta", "41x25"): 4.496,
}
"""Table III of the paper: encoder FLOPs (M) per forward pass."""

NAMED_MAPS = ("std", "high")


def parse_map(text: str) -> MapSpec:
    """``"RxC"`` (e.g. ``"81x49"``) -> a map over the paper's 2.0 m x 1.2 m extent (:meth:`MapSpec.parse`)."""
    return MapSpec.parse(text)


def named_map(name: str) -> MapSpec:
    """The shape of ``conf/map/<name>.yaml``; ``ValueError`` lists the valid names."""
    valid = group_options("map")
    if name not in valid:
        raise ValueError(f"unknown map {name!r}; valid values: {valid}")
    return MapSpec.from_config(compose([f"map={name}"]).map)


def encoder_config(name: str) -> DictConfig:
    """The composed ``conf/encoder/<name>.yaml``; ``ValueError`` lists the valid names."""
    valid = group_options("encoder")
    if name not in valid:
        raise ValueError(f"unknown encoder {name!r}; valid values: {valid}")
    return compose([f"encoder={name}"]).encoder


def build_encoder(name: str, spec: MapSpec) -> nn.Module:
    """Instantiate ``conf/encoder/<name>.yaml`` for a map; ``ValueError`` lists the valid names."""
    return instantiate_encoder(encoder_config(name), spec)


def example_inputs(spec: MapSpec, batch: int = 1, device: str = "cpu", seed: int = 0):
    """A proprio ``(B, 48)`` and a plausible elevation map ``(B, H, W, 3)`` [m] on the regular grid."""
    gen = torch.Generator().manual_seed(seed)
    xs = torch.linspace(-spec.length_x / 2, spec.length_x / 2, spec.rows)
    ys = torch.linspace(-spec.length_y / 2, spec.length_y / 2, spec.cols)
    gx, gy = torch.meshgrid(xs, ys, indexing="ij")
    z = 0.1 * torch.randn(batch, spec.rows, spec.cols, generator=gen) - 0.3
    grid = torch.stack((gx.expand_as(z), gy.expand_as(z), z), dim=-1)
    return torch.randn(batch, PROPRIO_DIM, generator=gen).to(device), grid.to(device)


def count_flops(encoder: nn.Module, spec: MapSpec) -> int:
    """FLOPs of one batch-1 forward pass of ``encoder`` (matrix products only, 2 per MAC), counted on its
    reference path (:func:`~deltaloco.models.terrain_model.export_copy`): a fast path computes the same
    products, some of them as elementwise multiply-sums that the counter does not see."""
    proprio, elevation_map = example_inputs(spec)
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        export_copy(encoder)(proprio, elevation_map)
    return int(counter.get_total_flops())


def flop_table(extra_maps: Sequence[str] = (), encoders: Sequence[str] | None = None) -> list[dict]:
    """Rows ``{"encoder", "map", "mflops", "paper_mflops"}`` for each encoder (default: all) x map."""
    maps = [named_map(n) for n in NAMED_MAPS] + [parse_map(t) for t in extra_maps]
    rows = []
    for name in group_options("encoder") if encoders is None else encoders:
        cfg = encoder_config(name)
        for spec in maps:
            mflops = count_flops(instantiate_encoder(cfg, spec), spec) / 1e6
            rows.append(
                {
                    "encoder": name,
                    "map": spec.tag,
                    "mflops": mflops,
                    "paper_mflops": PAPER_MFLOPS.get((name, spec.tag)),
                }
            )
    return rows


def format_table(rows: Sequence[dict]) -> str:
    lines = [f"{'encoder':<26}{'map':>9}{'MFLOPs':>12}{'paper':>10}"]
    for r in rows:
        paper = "" if r["paper_mflops"] is None else f"{r['paper_mflops']:.3f}"
        lines.append(f"{r['encoder']:<26}{r['map']:>9}{r['mflops']:>12.3f}{paper:>10}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m deltaloco.flops", description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--map", action="append", default=[], metavar="RxC", help="extra map size, repeatable"
    )
    parser.add_argument("--encoders", nargs="+", default=None, help="default: every conf/encoder option")
    parser.add_argument("--format", choices=("table", "json"), default="table")
    args = parser.parse_args(argv)
    try:
        rows = flop_table(args.map, args.encoders)
    except ValueError as err:
        parser.error(str(err))
    if args.format == "json":
        print(json.dumps([{k: r[k] for k in ("encoder", "map", "mflops")} for r in rows], indent=1))
    else:
        print(format_table(rows))


if __name__ == "__main__":
    main()
