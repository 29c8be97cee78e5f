"""Where an encoder's training step spends its time on the GPU (a diagnostic, not a benchmark table).

``python tools/gpu/profile_encoder.py [--encoder delta] [--map 26x16] [--batch 24576] [--sampler fused]
[--compile]`` times forward + backward of one PPO-sized mini-batch (4096 envs x 24 steps / 4 mini-batches =
24,576 samples by default), prints torch.profiler's top operators by device time, the number of kernels
launched per step and the share of the step's wall time the device was busy (low share: launch-bound),
then times the step with TF32 matmuls and under bf16 autocast. With ``--compile`` it also times
``torch.compile(encoder)``. ``--sampler`` (or ``--variant``) sets the encoder's execution options
(``reference``, ``fused`` or ``folded``: DELTA's ``sampler``, AME's ``attention``; python -m deltaloco.bench
encoders --help).

``--ops [--device cpu]`` instead counts the operators one forward + backward dispatches (torch.profiler
on any device, a small batch): top-level ops (what Python and autograd call, views included) and leaf
compute ops (no view or allocation ops, none of whose children compute), with the most frequent ones.
"""

from __future__ import annotations

import argparse
import collections
import time

import torch
from torch.profiler import ProfilerActivity, profile

from deltaloco.bench.encoders import VARIANT_BASES, variant_config
from deltaloco.flops import example_inputs, parse_map
from deltaloco.models.common import instantiate_encoder

VIEW_OPS = frozenset(
    f"aten::{name}"
    for name in (
        "view alias as_strided detach expand expand_as permute reshape _reshape_alias _unsafe_view t "
        "transpose unsqueeze squeeze slice select split split_with_sizes narrow unbind chunk flatten "
        "unflatten movedim view_as lift_fresh resolve_conj resolve_neg contiguous to _to_copy empty "
        "empty_like empty_strided new_empty new_empty_strided result_type item _local_scalar_dense"
    ).split()
)
"""Operators that only make views or allocate (never a kernel of their own); ``contiguous`` and
``to``/``_to_copy`` count through their ``copy_``."""


def _ops(name: str) -> bool:
    return name.startswith(("aten::", "deltaloco::"))


def count_ops(encoder, proprio, elevation_map) -> tuple[int, int, collections.Counter]:
    """(top-level ops, leaf compute ops, Counter of leaf compute op names) of one forward + backward."""
    _step(encoder, proprio, elevation_map)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        _step(encoder, proprio, elevation_map)
    events = prof.events()
    computing_children = collections.Counter(
        id(e.cpu_parent)
        for e in events
        if e.cpu_parent is not None and _ops(e.name) and e.name not in VIEW_OPS
    )
    top = [e for e in events if _ops(e.name) and (e.cpu_parent is None or not _ops(e.cpu_parent.name))]
    leaf = [e for e in events if _ops(e.name) and e.name not in VIEW_OPS and not computing_children[id(e)]]
    return len(top), len(leaf), collections.Counter(e.name for e in leaf)


def _step(encoder, proprio, elevation_map) -> None:
    encoder.zero_grad(set_to_none=True)
    encoder(proprio, elevation_map).square().mean().backward()


def _time(encoder, proprio, elevation_map, iters: int) -> float:
    for _ in range(3):
        _step(encoder, proprio, elevation_map)
    torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(iters):
        _step(encoder, proprio, elevation_map)
    torch.cuda.synchronize()
    return (time.perf_counter() - start) / iters


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--encoder", default="delta")
    parser.add_argument("--map", default="26x16")
    parser.add_argument("--batch", type=int, default=24576)
    parser.add_argument("--iters", type=int, default=10)
    parser.add_argument("--compile", action="store_true")
    parser.add_argument("--sampler", "--variant", default="reference", choices=VARIANT_BASES)
    parser.add_argument("--ops", action="store_true", help="count dispatched operators (any --device)")
    parser.add_argument("--device", default="cuda", help="with --ops: cpu or cuda")
    args = parser.parse_args()
    if (not args.ops or args.device.startswith("cuda")) and not torch.cuda.is_available():
        parser.error(
            "needs a CUDA device (this profiles the GPU's training step); on the CPU use --ops --device cpu "
            "(operator counts) or python -m cProfile"
        )
    spec = parse_map(args.map)
    torch.manual_seed(0)
    device = args.device if args.ops else "cuda"
    encoder = instantiate_encoder(variant_config(args.encoder, args.sampler), spec).to(device)
    if args.ops:
        batch = min(args.batch, 8)
        top, leaf, names = count_ops(encoder, *example_inputs(spec, batch=batch, device=device))
        print(
            f"{args.encoder} {args.map} {args.sampler} on {device}, batch {batch}, one forward + backward: "
            f"{top} top-level ops, {leaf} leaf compute ops"
        )
        print("  " + ", ".join(f"{k.split('::')[-1]} {v}" for k, v in names.most_common(30)))
        return
    proprio, elevation_map = example_inputs(spec, batch=args.batch, device="cuda")
    eager = _time(encoder, proprio, elevation_map, args.iters)
    print(
        f"{args.encoder} {args.map} {args.sampler} batch {args.batch}: eager {eager * 1e3:.2f} ms/step "
        f"({args.batch / eager:,.0f} samples/s)",
        flush=True,
    )
    with profile(activities=[ProfilerActivity.CPU, ProfilerActivity.CUDA]) as prof:
        for _ in range(3):
            _step(encoder, proprio, elevation_map)
        torch.cuda.synchronize()
    events = prof.key_averages()
    device_us = sum(e.self_device_time_total for e in events) / 3
    kernels = sum(e.count for e in events if e.device_type.name == "CUDA") / 3
    print(
        f"per step: device busy {device_us / 1e3:.2f} ms of {eager * 1e3:.2f} ms wall "
        f"({device_us / 1e3 / (eager * 1e3):.0%}), {kernels:.0f} kernels",
        flush=True,
    )
    print(events.table(sort_by="self_device_time_total", row_limit=25, max_name_column_width=60))
    torch.set_float32_matmul_precision("high")
    tf32 = _time(encoder, proprio, elevation_map, args.iters)
    print(f"matmul_precision=high (TF32): {tf32 * 1e3:.2f} ms/step ({eager / tf32:.2f}x)", flush=True)
    torch.set_float32_matmul_precision("highest")
    with torch.autocast("cuda", dtype=torch.bfloat16):
        bf16 = _time(encoder, proprio, elevation_map, args.iters)
    print(f"autocast bf16: {bf16 * 1e3:.2f} ms/step ({eager / bf16:.2f}x)", flush=True)
    if args.compile:
        try:
            compiled = torch.compile(encoder)
            t = _time(compiled, proprio, elevation_map, args.iters)
            print(
                f"torch.compile: {t * 1e3:.2f} ms/step ({args.batch / t:,.0f} samples/s, "
                f"{eager / t:.2f}x eager)",
                flush=True,
            )
        except Exception as exc:  # noqa: BLE001 - report whatever the compiler stack raises
            print(f"torch.compile failed: {type(exc).__name__}: {str(exc)[:500]}")


if __name__ == "__main__":
    main()
