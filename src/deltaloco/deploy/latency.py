"""CPU latency of one batch-1 inference of the exported policy (onnxruntime and TorchScript).

A benchmark, not a test: ``python -m deltaloco.export run=<run> latency=true``. Each backend runs ``warmup``
untimed inferences, then ``runs`` timed ones (``time.perf_counter_ns`` around each call, inputs prepared
beforehand); reported are the median, p99 and mean in milliseconds, with the thread count used.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from deltaloco.deploy.onnx_export import INPUT_NAMES, onnx_session
from deltaloco.deploy.parity import random_inputs


def time_calls(fn: Callable[[], object], *, runs: int, warmup: int) -> dict[str, float]:
    """Median / p99 / mean / min wall time [ms] of ``runs`` calls of ``fn`` after ``warmup`` calls."""
    if runs < 1 or warmup < 0:
        raise ValueError(f"runs must be >= 1 and warmup >= 0, got {runs}, {warmup}")
    for _ in range(warmup):
        fn()
    samples = np.empty(runs, dtype=np.float64)
    for i in range(runs):  # timed calls, one inference each
        start = time.perf_counter_ns()
        fn()
        samples[i] = (time.perf_counter_ns() - start) * 1e-6
    return {
        "median_ms": float(np.median(samples)),
        "p99_ms": float(np.percentile(samples, 99)),
        "mean_ms": float(samples.mean()),
        "min_ms": float(samples.min()),
        "runs": int(runs),
    }


def measure_latency(
    *,
    onnx_path: str | Path,
    torchscript_path: str | Path,
    rows: int,
    cols: int,
    length_x: float,
    length_y: float,
    runs: int = 1000,
    warmup: int = 50,
    threads: int = 1,
) -> dict[str, dict[str, float]]:
    """``{"onnxruntime": stats, "torchscript": stats}`` of batch-1 inference on the CPU (see module doc).

    ``threads`` is used for both backends (onnxruntime intra-op threads, ``torch.set_num_threads``; the
    previous torch setting is restored).
    """
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    p, m = random_inputs(1, rows=rows, cols=cols, length_x=length_x, length_y=length_y)
    feeds = {INPUT_NAMES[0]: p.numpy(), INPUT_NAMES[1]: m.numpy()}
    session = onnx_session(onnx_path, threads=threads)
    module = torch.jit.load(str(torchscript_path), map_location="cpu").eval()
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        result = {"onnxruntime": time_calls(lambda: session.run(None, feeds), runs=runs, warmup=warmup)}
        with torch.inference_mode():
            result["torchscript"] = time_calls(lambda: module(p, m), runs=runs, warmup=warmup)
    finally:
        torch.set_num_threads(previous)
    for stats in result.values():
        stats["threads"] = threads
    return result
