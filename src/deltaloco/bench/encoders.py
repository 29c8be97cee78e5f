"""Encoder training throughput: forward + backward samples/s for every encoder x map size x variant.

``python -m deltaloco.bench encoders [--device cuda] [--batch 4096] [--maps 26x16 41x25 81x49 161x97]
[--variants reference fused folded fused+compile] [--compile-mode default] [--out DIR]`` writes ``encoders.md``
(tables with card, commit, date), ``encoders.json`` and ``encoders.png`` into ``--out`` (default: a new
``runs/bench/encoders-<UTC time>/``, so no run overwrites another's or the published ``results/bench``; named, ``results/bench`` is
never rewritten with rows of another kind of device: :mod:`deltaloco.published`).

A variant is ``reference``, ``fused`` or ``folded`` (:data:`VARIANT_BASES`: every
:data:`~deltaloco.config.ENCODER_EXECUTION_KEYS` option of the encoder that takes that value set to it,
the others to ``reference``; e.g. ``fused``: DELTA's ``sampler`` and AME's ``attention``, ``folded``:
AME's ``attention`` only; an encoder the variant changes nothing for is measured once), optionally ``+compile`` (``nn.Module.compile`` of the encoder
with ``--compile-mode``; compilation happens in the warm-up). Ratios are taken inside one run: to AME
with the same variant at the same map, and to the same encoder's ``reference``.

Each measurement: warm-up steps, then timed steps bracketed by device synchronisation. A step is
forward, a scalar loss and backward over the whole batch; if the batch does not fit in memory it is
processed in chunks (halving until a step fits) with gradient accumulation; the chunk is reported in
both outputs and marked in the table.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from deltaloco.config import ENCODER_EXECUTION_KEYS, group_options, resolve_device
from deltaloco.flops import encoder_config, example_inputs, parse_map
from deltaloco.models import EXECUTION_OPTIONS
from deltaloco.models.common import instantiate_encoder
from deltaloco.models.terrain_model import COMPILE_MODES
from deltaloco.obs_layout import MapSpec
from deltaloco.provenance import device_name, git_commit
from deltaloco.published import check_published_rows

DEFAULT_MAPS = ("26x16", "41x25", "81x49", "161x97")
BASELINE = "ame"
REFERENCE = "reference"
VARIANT_BASES = tuple(dict.fromkeys(v for values in EXECUTION_OPTIONS.values() for v in values))
"""A variant's execution options: every :data:`ENCODER_EXECUTION_KEYS` key of an encoder that takes this
value set to it, the others to ``reference`` (``reference``, ``fused``, ``folded``: the computation paths
of :data:`~deltaloco.models.EXECUTION_OPTIONS`)."""
COMPILE_SUFFIX = "+compile"


def parse_variant(text: str) -> tuple[str, bool]:
    """``"fused+compile"`` -> ``("fused", True)``; ``ValueError`` lists the valid forms."""
    base, compiled = (text[: -len(COMPILE_SUFFIX)], True) if text.endswith(COMPILE_SUFFIX) else (text, False)
    if base not in VARIANT_BASES:
        valid = [f"{b}{c}" for b in VARIANT_BASES for c in ("", COMPILE_SUFFIX)]
        raise ValueError(f"unknown variant {text!r}; valid values: {valid}")
    return base, compiled


def variant_config(name: str, base: str) -> DictConfig:
    """``conf/encoder/<name>.yaml`` with every execution option it has set to ``base`` where the option
    takes that value, to ``reference`` where it does not."""
    cfg = encoder_config(name)
    for key in ENCODER_EXECUTION_KEYS:
        if key in cfg:
            cfg[key] = base if base in EXECUTION_OPTIONS[key] else REFERENCE
    return cfg


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _step(encoder: torch.nn.Module, proprio: torch.Tensor, elevation_map: torch.Tensor, chunk: int) -> None:
    encoder.zero_grad(set_to_none=True)
    for p_chunk, m_chunk in zip(proprio.split(chunk), elevation_map.split(chunk)):
        encoder(p_chunk, m_chunk).square().mean().backward()


def measure(
    name: str,
    spec: MapSpec,
    *,
    batch: int,
    device: torch.device,
    warmup: int,
    iters: int,
    variant: str = REFERENCE,
    compile_mode: str = "default",
    compile_backend: str = "inductor",
) -> tuple[float, int]:
    """(samples/s, chunk) of forward+backward for encoder ``name`` on map ``spec`` in ``variant``.

    The chunk starts at ``batch`` and halves on CUDA out-of-memory until a step fits."""
    base, compiled = parse_variant(variant)
    torch.manual_seed(0)
    encoder = instantiate_encoder(variant_config(name, base), spec).to(device)
    if compiled:
        encoder.compile(mode=compile_mode, backend=compile_backend)
    proprio, elevation_map = example_inputs(spec, batch=batch, device=str(device))
    chunk = batch
    while True:
        try:
            for _ in range(max(warmup, 1)):
                _step(encoder, proprio, elevation_map, chunk)
            _sync(device)
            break
        except torch.OutOfMemoryError:
            if chunk == 1:
                raise
        # Out of the except block, so the traceback no longer pins the failed step's tensors.
        encoder.zero_grad(set_to_none=True)
        gc.collect()
        if device.type == "cuda":
            torch.cuda.empty_cache()
        chunk = (chunk + 1) // 2
        print(f"  {name} {spec.tag}: out of memory, retrying in chunks of {chunk}", flush=True)
    start = time.perf_counter()
    for _ in range(iters):
        _step(encoder, proprio, elevation_map, chunk)
    _sync(device)
    elapsed = time.perf_counter() - start
    del encoder, proprio, elevation_map
    if device.type == "cuda":
        torch.cuda.empty_cache()
    return batch * iters / elapsed, chunk


def _cell(r: dict) -> str:
    ratios = []
    if r.get("ratio_to_ame") is not None:
        ratios.append(f"{r['ratio_to_ame']:.2f}x AME")
    if r.get("speedup") is not None and r["variant"] != REFERENCE:
        ratios.append(f"{r['speedup']:.2f}x ref")
    mark = "*" if r["chunk"] < r["batch"] else ""
    same = "=" if r.get("same_as") else ""
    return f"{r['samples_per_s']:,.0f}{same}" + (f" ({', '.join(ratios)})" if ratios else "") + mark


def render_markdown(
    rows: Sequence[dict], *, device: str, commit: str, date: str, batch: int, command: str = ""
) -> str:
    maps = list(dict.fromkeys(r["map"] for r in rows))
    encoders = list(dict.fromkeys(r["encoder"] for r in rows))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    by_key = {(r["encoder"], r["variant"], r["map"]): r for r in rows}
    lines = [
        "# Encoder throughput (forward + backward)",
        "",
        f"- device: {device}",
        f"- commit: {commit}",
        f"- date: {date}",
        *([f"- command: `{command}`"] if command else []),
        f"- batch: {batch} samples per step; samples/s (ratio to {BASELINE.upper()} in the same variant at "
        "the same map size; ratio to the same encoder's reference)",
        "",
        "| encoder | variant | " + " | ".join(maps) + " |",
        "|---|---|" + "---|" * len(maps),
    ]
    chunked, same = [], False
    for enc in encoders:
        for var in variants:
            cells = []
            for m in maps:
                r = by_key.get((enc, var, m))
                cells.append("" if r is None else _cell(r))
                if r is not None and r["chunk"] < r["batch"]:
                    chunked.append(f"{enc} {var} at {m}: chunks of {r['chunk']}")
                same = same or bool(r and r.get("same_as"))
            if any(cells):
                lines.append(f"| {enc} | {var} | " + " | ".join(cells) + " |")
    if len(variants) > 1:
        lines += [
            "",
            f"Fastest variant per encoder (ratio to {BASELINE.upper()}'s fastest at the same map):",
            "",
        ]
        lines += ["| encoder | " + " | ".join(maps) + " |", "|---|" + "---|" * len(maps)]
        best = {
            (e, m): max(
                (r for r in rows if r["encoder"] == e and r["map"] == m), key=lambda r: r["samples_per_s"]
            )
            for e in encoders
            for m in maps
            if any(r["encoder"] == e and r["map"] == m for r in rows)
        }
        for enc in encoders:
            cells = []
            for m in maps:
                r, base = best.get((enc, m)), best.get((BASELINE, m))
                if r is None:
                    cells.append("")
                    continue
                ratio = f", {r['samples_per_s'] / base['samples_per_s']:.2f}x" if base else ""
                cells.append(f"{r['samples_per_s']:,.0f} ({r['variant']}{ratio})")
            lines.append(f"| {enc} | " + " | ".join(cells) + " |")
    if same:
        lines += ["", "= the variant changes nothing for this encoder: the measurement of the equal variant"]
    if chunked:
        lines += [
            "",
            "\\* did not fit in memory at full batch; gradient-accumulated over " + "; ".join(chunked),
        ]
    return "\n".join(lines) + "\n"


def run(
    *,
    encoders: Sequence[str],
    maps: Sequence[str],
    batch: int,
    device: str,
    warmup: int,
    iters: int,
    out: Path,
    variants: Sequence[str] = (REFERENCE,),
    compile_mode: str = "default",
    compile_backend: str = "inductor",
    command: str = "",
) -> list[dict]:
    """Measure every encoder x map x variant, write ``encoders.md``, ``encoders.json`` and
    ``encoders.png`` into ``out``."""
    valid = group_options("encoder")
    unknown = [e for e in encoders if e not in valid]
    if unknown:
        raise ValueError(f"unknown encoder(s) {unknown}; valid values: {valid}")
    if batch < 1 or iters < 1 or warmup < 0:
        raise ValueError(f"need batch >= 1, iters >= 1, warmup >= 0; got {batch}, {iters}, {warmup}")
    for v in variants:
        parse_variant(v)
    if compile_mode not in COMPILE_MODES:
        raise ValueError(f"unknown --compile-mode {compile_mode!r}; valid values: {list(COMPILE_MODES)}")
    specs = [parse_map(m) for m in maps]
    dev = torch.device(resolve_device(device))
    card, commit = device_name(dev), git_commit()
    check_published_rows(Path(out) / "encoders.json", card)  # before measuring anything
    rows: list[dict] = []
    measured: dict[tuple, dict] = {}  # (encoder, map, options, compiled) -> the row that measured it
    total = len(specs) * len(encoders) * len(variants)
    for spec in specs:
        for name in encoders:
            for variant in variants:
                base, compiled = parse_variant(variant)
                key = (name, spec.tag, str(OmegaConf.to_container(variant_config(name, base))), compiled)
                row = {"encoder": name, "map": spec.tag, "variant": variant, "batch": batch}
                print(f"[{len(rows) + 1}/{total}] {name} {spec.tag} {variant} batch {batch}", flush=True)
                if key in measured:
                    same = measured[key]
                    row.update(
                        samples_per_s=same["samples_per_s"], chunk=same["chunk"], same_as=same["variant"]
                    )
                    print(f"  same as {same['variant']}", flush=True)
                else:
                    rate, chunk = measure(
                        name,
                        spec,
                        batch=batch,
                        device=dev,
                        warmup=warmup,
                        iters=iters,
                        variant=variant,
                        compile_mode=compile_mode,
                        compile_backend=compile_backend,
                    )
                    print(f"  {rate:,.0f} samples/s", flush=True)
                    row.update(samples_per_s=rate, chunk=chunk)
                    measured[key] = row
                if compiled:
                    row["compile_mode"] = compile_mode
                row.update(device=card, commit=commit)
                rows.append(row)
                _write(rows, out=out, card=card, commit=commit, batch=batch, command=command)
    from deltaloco.bench.plot import plot_encoders

    plot_encoders(rows, out)
    print(f"wrote {out / 'encoders.md'}, {out / 'encoders.json'} and {out / 'encoders.png'}", flush=True)
    return rows


def _write(rows: list[dict], *, out: Path, card: str, commit: str, batch: int, command: str) -> None:
    """(Re)write both files after every measurement, so a run cut short keeps what it measured."""
    base = {(r["variant"], r["map"]): r["samples_per_s"] for r in rows if r["encoder"] == BASELINE}
    ref = {(r["encoder"], r["map"]): r["samples_per_s"] for r in rows if r["variant"] == REFERENCE}
    for r in rows:
        b = base.get((r["variant"], r["map"]))
        r["ratio_to_ame"] = r["samples_per_s"] / b if b else None
        rr = ref.get((r["encoder"], r["map"]))
        r["speedup"] = r["samples_per_s"] / rr if rr else None
    out.mkdir(parents=True, exist_ok=True)
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    (out / "encoders.md").write_text(
        render_markdown(rows, device=card, commit=commit, date=date, batch=batch, command=command)
    )
    (out / "encoders.json").write_text(json.dumps(rows, indent=1) + "\n")


def default_out() -> Path:
    """``runs/bench/encoders-<UTC time>``: a new folder per run (the published results/bench only on
    request, with ``--out results/bench``)."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%d-%H%M%S")
    return Path("runs") / "bench" / f"encoders-{stamp}"


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m deltaloco.bench encoders", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--device", default="auto", help="cuda, cpu or auto (cuda when available)")
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--maps", nargs="+", default=list(DEFAULT_MAPS), metavar="RxC")
    parser.add_argument("--encoders", nargs="+", default=None, help="default: every conf/encoder option")
    parser.add_argument(
        "--variants",
        nargs="+",
        default=[REFERENCE],
        metavar="VARIANT",
        help=f"{', '.join(VARIANT_BASES)}, each optionally +compile (default: reference)",
    )
    parser.add_argument(
        "--compile-mode", default="default", help=f"torch.compile mode: {', '.join(COMPILE_MODES)}"
    )
    parser.add_argument(
        "--compile-backend", default="inductor", help="torch.compile backend (tests: aot_eager)"
    )
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--iters", type=int, default=20)
    parser.add_argument(
        "--out", type=Path, default=None, help="default: a new runs/bench/encoders-<UTC time>"
    )
    args = parser.parse_args(argv)
    command = "python -m deltaloco.bench encoders " + shlex.join(sys.argv[1:] if argv is None else argv)
    try:
        run(
            encoders=args.encoders or group_options("encoder"),
            maps=args.maps,
            batch=args.batch,
            device=args.device,
            warmup=args.warmup,
            iters=args.iters,
            out=args.out or default_out(),
            variants=args.variants,
            compile_mode=args.compile_mode,
            compile_backend=args.compile_backend,
            command=command.strip(),
        )
    except ValueError as err:
        parser.error(str(err))


if __name__ == "__main__":
    main()
