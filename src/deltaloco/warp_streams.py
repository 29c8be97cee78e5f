"""Warp's view of torch's CUDA stream: one long-lived ``wp.Stream`` per (device, CUDA stream).

Every warp kernel that reads or writes torch tensors is launched on torch's current stream, so that it is
ordered with the torch work around it and lands in a CUDA graph that torch captures. The warp handle for
that stream must outlive the capture: a ``wp.Stream`` that wraps an external stream unregisters the stream
from warp when it is garbage-collected, which erases warp's record of a capture running on it (later
``capture_while`` / ``capture_end`` fail with "unknown stream") and resets warp's current stream to the
legacy default stream (warp's next allocation then breaks the capture: CUDA error 900). A fresh
``wp.stream_from_torch(...)`` per launch does exactly that. :func:`warp_stream` hands out one cached
handle per stream instead; nothing else in deltaloco wraps a torch stream.
"""

from __future__ import annotations

from typing import Any

import torch

__all__ = ["warp_stream"]

# (torch device string, CUDA stream handle) -> wp.Stream; a handful of entries per process (torch's
# current stream and its graph-capture side streams).
_STREAMS: dict[tuple[str, int], Any] = {}


def warp_stream(device: torch.device | str) -> Any:
    """The cached ``wp.Stream`` of torch's current stream on ``device``; None on the CPU.

    Safe to call inside a CUDA graph capture (the first call for a capture stream registers it with warp;
    the handle is never released, so warp keeps its record of the capture).
    """
    device = torch.device(device)
    if device.type != "cuda":
        return None
    import warp as wp

    torch_stream = torch.cuda.current_stream(device)
    key = (str(device), int(torch_stream.cuda_stream))
    stream = _STREAMS.get(key)
    if stream is None:
        stream = _STREAMS[key] = wp.stream_from_torch(torch_stream)
    return stream
