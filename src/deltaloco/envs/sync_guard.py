"""Count the calls that would synchronise a GPU with the host, on any device (the CPU included).

A CUDA graph of the env step (``env.cuda_graph=step``) cannot contain a host sync, and an eager step on a
GPU stalls at every one. ``torch.cuda.set_sync_debug_mode`` finds torch's syncs, but only on cuda and
only inside torch; :func:`count_host_syncs` finds the *calls* that sync on cuda by wrapping them while
the block runs, so that a CPU test can assert that a step makes none:

- torch: ``Tensor.item / tolist / cpu / numpy``, ``bool() / int() / float()`` of a tensor (a Python
  branch on a device value), ``nonzero`` / ``argwhere`` / ``masked_select`` / ``unique`` / ``bincount``
  (outputs sized by device data), one-argument ``torch.where``, indexing or assigning through a bool
  mask (``x[mask]``, ``x[mask] = v``), ``repeat_interleave`` with tensor repeats, ``torch.cuda.synchronize``,
  ``torch.tensor`` / ``torch.as_tensor`` of host data with a ``device`` (a blocking host-to-device copy,
  which on cuda waits for the stream: on the CPU the device is the CPU, so every such call is counted);
- warp: ``array.numpy / list``, ``wp.synchronize / synchronize_device / synchronize_stream``.

Usage::

    with count_host_syncs() as syncs:
        env.step(actions)
    assert not syncs, syncs          # Counter {"Tensor.item": 3, ...}; empty when nothing synced
"""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Callable, Iterator
from typing import Any

import torch


def _has_bool_mask(index: Any) -> bool:
    items = index if isinstance(index, tuple) else (index,)
    return any(isinstance(i, torch.Tensor) and i.dtype == torch.bool and i.dim() > 0 for i in items)


def _counting(counter: Counter, name: str, fn: Callable, when: Callable[..., bool] | None = None) -> Callable:
    def wrapper(*args, **kwargs):
        if not counter["_inside"] and (when is None or when(*args, **kwargs)):
            counter[name] += 1
        counter["_inside"] += 1  # calls made by a counted call (e.g. bool() inside tolist) are not new syncs
        try:
            return fn(*args, **kwargs)
        finally:
            counter["_inside"] -= 1

    wrapper.__wrapped__ = fn  # type: ignore[attr-defined]
    return wrapper


def _targets() -> list[tuple[Any, str, str, Callable[..., bool] | None]]:
    """(owner, attribute, counted name, predicate) of every wrapped call."""
    import warp as wp

    t = torch.Tensor
    out: list[tuple[Any, str, str, Callable[..., bool] | None]] = [
        (t, name, f"Tensor.{name}", None)
        for name in (
            "item",
            "tolist",
            "cpu",
            "numpy",
            "__bool__",
            "__int__",
            "__float__",
            "nonzero",
            "argwhere",
            "masked_select",
            "unique",
            "bincount",
        )
    ]
    out += [
        (t, "__getitem__", "Tensor[bool mask]", lambda self, index: _has_bool_mask(index)),
        (t, "__setitem__", "Tensor[bool mask] =", lambda self, index, value: _has_bool_mask(index)),
        (
            t,
            "repeat_interleave",
            "Tensor.repeat_interleave(tensor)",
            lambda self, repeats, *a, **k: isinstance(repeats, torch.Tensor),
        ),
    ]
    out += [
        (torch, name, f"torch.{name}", None) for name in ("nonzero", "argwhere", "masked_select", "unique")
    ]
    out += [
        (torch, "bincount", "torch.bincount", None),
        # host data copied to a device: a blocking host-to-device copy waits for the stream on cuda
        (torch, "tensor", "torch.tensor(device=)", lambda *a, **k: k.get("device") is not None),
        (
            torch,
            "as_tensor",
            "torch.as_tensor(host data, device=)",
            lambda data, *a, **k: k.get("device") is not None and not isinstance(data, torch.Tensor),
        ),
        (torch, "where", "torch.where(cond)", lambda *a, **k: len(a) + len(k) == 1),
        (torch.cuda, "synchronize", "torch.cuda.synchronize", None),
        (wp.array, "numpy", "wp.array.numpy", None),
        (wp.array, "list", "wp.array.list", None),
        (wp, "synchronize", "wp.synchronize", None),
        (wp, "synchronize_device", "wp.synchronize_device", None),
        (wp, "synchronize_stream", "wp.synchronize_stream", None),
    ]
    return out


@contextlib.contextmanager
def count_host_syncs() -> Iterator[Counter]:
    """Count host-syncing calls made inside the block (see the module docstring); yields the Counter.

    The Counter holds only counted names once the block exits (empty: no sync). Not thread-safe: it
    patches torch and warp for the whole process while the block runs.
    """
    counter: Counter = Counter()
    saved = []
    for owner, attr, name, when in _targets():
        original = getattr(owner, attr)
        saved.append((owner, attr, original))
        setattr(owner, attr, _counting(counter, name, original, when))
    try:
        yield counter
    finally:
        for owner, attr, original in reversed(saved):
            setattr(owner, attr, original)
        del counter["_inside"]
