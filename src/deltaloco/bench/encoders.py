"""Encoder training throughput: forward + backward samples/s for every encoder x map size.

``python -m deltaloco.bench encoders [--device cuda] [--batch 4096] [--maps 26x16 41x25 81x49 161x97]
[--out results/bench]`` writes ``encoders.md`` (table with card, commit, date) and ``encoders.json``
into ``--out``. Each measurement: warm-up steps, then timed steps bracketed by device synchronisation.
A step is forward, a scalar loss and backward over the whole batch; if the batch does not fit in
memory it is processed in chunks (halving until a step fits) with gradient accumulation; the chunk
is reported in both outputs and marked in the table.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from deltaloco.config import group_options, resolve_device
from deltaloco.flops import MapSpec, build_encoder, example_inputs, parse_map
from deltaloco.provenance import device_name, git_commit

DEFAULT_MAPS = ("26x16", "41x25", "81x49", "161x97")
BASELINE = "ame"


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _step(encoder: torch.nn.Module, proprio: torch.Tensor, elevation_map: torch.Tensor, chunk: int) -> None:
    encoder.zero_grad(set_to_none=True)
    for p_chunk, m_chunk in zip(proprio.split(chunk), elevation_map.split(chunk)):
        encoder(p_chunk, m_chunk).square().mean().backward()


def measure(
    name: str, spec: MapSpec, *, batch: int, device: torch.device, warmup: int, iters: int
) -> tuple[float, int]:
    """(samples/s, chunk) of forward+backward for encoder ``name`` on map ``spec``.

    The chunk starts at ``batch`` and halves on CUDA out-of-memory until a step fits."""
    torch.manual_seed(0)
    encoder = build_encoder(name, spec).to(device)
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


def render_markdown(rows: Sequence[dict], *, device: str, commit: str, date: str, batch: int) -> str:
    maps = list(dict.fromkeys(r["map"] for r in rows))
    encoders = list(dict.fromkeys(r["encoder"] for r in rows))
    by_key = {(r["encoder"], r["map"]): r for r in rows}
    lines = [
        "# Encoder throughput (forward + backward)",
        "",
        f"- device: {device}",
        f"- commit: {commit}",
        f"- date: {date}",
        f"- batch: {batch} samples per step; samples/s (ratio to {BASELINE.upper()} at the same map size)",
        "",
        "| encoder | " + " | ".join(maps) + " |",
        "|---|" + "---|" * len(maps),
    ]
    chunked = []
    for enc in encoders:
        cells = []
        for m in maps:
            r = by_key.get((enc, m))
            if r is None:
                cells.append("")
                continue
            ratio = "" if r["ratio_to_ame"] is None else f" ({r['ratio_to_ame']:.2f}x)"
            mark = "*" if r["chunk"] < r["batch"] else ""
            cells.append(f"{r['samples_per_s']:,.0f}{ratio}{mark}")
            if mark:
                chunked.append(f"{enc} at {m}: chunks of {r['chunk']}")
        lines.append(f"| {enc} | " + " | ".join(cells) + " |")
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
) -> list[dict]:
    """Measure every encoder x map, write ``encoders.md`` and ``encoders.json`` into ``out``."""
    valid = group_options("encoder")
    unknown = [e for e in encoders if e not in valid]
    if unknown:
        raise ValueError(f"unknown encoder(s) {unknown}; valid values: {valid}")
    if batch < 1 or iters < 1 or warmup < 0:
        raise ValueError(f"need batch >= 1, iters >= 1, warmup >= 0; got {batch}, {iters}, {warmup}")
    specs = [parse_map(m) for m in maps]
    dev = torch.device(resolve_device(device))
    card, commit = device_name(dev), git_commit()
    rows = []
    for spec in specs:
        for name in encoders:
            print(
                f"[{len(rows) + 1}/{len(specs) * len(encoders)}] {name} {spec.tag} batch {batch}", flush=True
            )
            rate, chunk = measure(name, spec, batch=batch, device=dev, warmup=warmup, iters=iters)
            print(f"  {rate:,.0f} samples/s", flush=True)
            rows.append(
                {
                    "encoder": name,
                    "map": spec.tag,
                    "batch": batch,
                    "samples_per_s": rate,
                    "device": card,
                    "commit": commit,
                    "chunk": chunk,
                }
            )
            _write(rows, out=out, card=card, commit=commit, batch=batch)
    print(f"wrote {out / 'encoders.md'} and {out / 'encoders.json'}", flush=True)
    return rows


def _write(rows: list[dict], *, out: Path, card: str, commit: str, batch: int) -> None:
    """(Re)write both files after every measurement, so a run cut short keeps what it measured."""
    base = {r["map"]: r["samples_per_s"] for r in rows if r["encoder"] == BASELINE}
    for r in rows:
        r["ratio_to_ame"] = r["samples_per_s"] / base[r["map"]] if r["map"] in base else None
    out.mkdir(parents=True, exist_ok=True)
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    (out / "encoders.md").write_text(
        render_markdown(rows, device=card, commit=commit, date=date, batch=batch)
    )
    (out / "encoders.json").write_text(json.dumps(rows, indent=1) + "\n")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m deltaloco.bench encoders", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--device", default="auto", help="cuda, cpu or auto (cuda when available)")
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--maps", nargs="+", default=list(DEFAULT_MAPS), metavar="RxC")
    parser.add_argument("--encoders", nargs="+", default=None, help="default: every conf/encoder option")
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--iters", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args(argv)
    try:
        run(
            encoders=args.encoders or group_options("encoder"),
            maps=args.maps,
            batch=args.batch,
            device=args.device,
            warmup=args.warmup,
            iters=args.iters,
            out=args.out,
        )
    except ValueError as err:
        parser.error(str(err))


if __name__ == "__main__":
    main()
