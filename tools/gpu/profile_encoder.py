"""Where an encoder's training step spends its time on the GPU (a diagnostic, not a benchmark table).

``python tools/gpu/profile_encoder.py [--encoder delta] [--map 26x16] [--batch 24576] [--compile]``
times forward + backward of one PPO-sized mini-batch (4096 envs x 24 steps / 4 mini-batches = 24,576
samples by default), prints torch.profiler's top operators by device time, the number of kernels
launched per step and the share of the step's wall time the device was busy (low share: launch-bound),
then times the step with TF32 matmuls and under bf16 autocast. With ``--compile`` it also times
``torch.compile(encoder)``.
"""

from __future__ import annotations

import argparse
import time

import torch
from torch.profiler import ProfilerActivity, profile

from deltaloco.flops import build_encoder, example_inputs, parse_map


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
    args = parser.parse_args()
    if not torch.cuda.is_available():
        parser.error(
            "needs a CUDA device (this profiles the GPU's training step); on the CPU use python -m cProfile"
        )
    spec = parse_map(args.map)
    torch.manual_seed(0)
    encoder = build_encoder(args.encoder, spec).cuda()
    proprio, elevation_map = example_inputs(spec, batch=args.batch, device="cuda")
    eager = _time(encoder, proprio, elevation_map, args.iters)
    print(
        f"{args.encoder} {args.map} batch {args.batch}: eager {eager * 1e3:.2f} ms/step "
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
