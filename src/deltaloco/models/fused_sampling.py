"""Fused patch sampling: :func:`~deltaloco.models.patch_sampling.sample_patch_inputs` in one warp kernel.

:func:`fused_patch_inputs` returns what ``sample_patch_inputs`` returns, the elevation at every patch
point ``(B, N, Q)`` and every channel at each patch centre ``(B, N, C)``, with the same arithmetic as its
two ``grid_sample`` calls (bilinear, ``align_corners=True``, border clamp), but in one kernel launch over
every (batch, point, patch offset) plus the centre. With ``relative=True`` the patch comes out
centre-relative (each elevation minus the centre's, :func:`~deltaloco.models.patch_sampling.centre_relative`),
so the subtraction and its backward need no kernels of their own; the offsets' order is the output's
order, so a caller can ask for any arrangement of the patch (DELTA's adaptive patch asks for its centre
block first).

Gradients: w.r.t. the centres only, by a hand-written backward kernel with one thread per (batch, point)
that sums over its patch (no atomics); where a coordinate is clamped at the border its gradient is zero,
as in ``grid_sample``. **No gradient reaches the map** (it is an observation, never optimised) nor the
patch offsets (fixed buffers); asking for one raises instead of silently returning zero.

The op is a ``torch.library`` custom op (``deltaloco::patch_inputs``) with a fake implementation and a
registered autograd formula, so ``torch.compile`` keeps it as one opaque node (its backward is the op
``deltaloco::patch_inputs_backward``). Kernels run on torch's current CUDA stream on zero-copy views of
the tensors, allocate nothing outside torch and never synchronise, so the op may be captured in a CUDA
graph; on the CPU the same kernels run through warp's CPU backend. Warp is imported on the first call.
Float32 and float64 are supported.
"""

from __future__ import annotations

import torch

from deltaloco.warp_streams import warp_stream

LAYOUTS = ("channels_first", "channels_last")
"""Map layouts :func:`fused_patch_inputs` reads: ``(B, C, H, W)`` or ``(B, H, W, C)``."""


def fused_patch_inputs(
    elevation_map: torch.Tensor,
    centres: torch.Tensor,
    offsets: torch.Tensor,
    length_x: float,
    length_y: float,
    *,
    layout: str = "channels_first",
    relative: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(patch_z (B, N, Q), centre_xyz (B, N, C))`` of a normalised map at ``centres (B, N, 2)`` [m]
    with ``offsets (Q, 2)`` [m]; the map's last channel is the elevation.

    Args:
        elevation_map: ``(B, C, H, W)`` (``layout="channels_first"``, what
            :func:`~deltaloco.models.patch_sampling.channels_first` returns) or ``(B, H, W, C)``
            (``"channels_last"``); any strides.
        centres, offsets: metric base-frame locations, as for ``sample_patch_inputs``.
        length_x, length_y: map extent [m].
        relative: return ``patch_z`` minus the elevation at the centre (exactly
            ``centre_relative(patch_z)`` when the offsets hold ``(0, 0)``).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"unknown map layout {layout!r}; valid values: {list(LAYOUTS)}")
    if elevation_map.dim() != 4 or centres.dim() != 3 or centres.shape[-1] != 2 or offsets.dim() != 2:
        raise ValueError(
            "need a 4-d map, centres (B, N, 2) and offsets (Q, 2); got "
            f"{tuple(elevation_map.shape)}, {tuple(centres.shape)}, {tuple(offsets.shape)}"
        )
    if elevation_map.dtype not in (torch.float32, torch.float64):
        raise ValueError(f"the map must be float32 or float64, got {elevation_map.dtype}")
    if elevation_map.requires_grad and torch.is_grad_enabled():
        raise ValueError(
            "fused patch sampling gives no gradient w.r.t. the map (an observation); detach it, or use "
            "encoder.sampler=reference for map gradients"
        )
    hwc = elevation_map.permute(0, 2, 3, 1) if layout == "channels_first" else elevation_map
    if centres.dtype != hwc.dtype:
        centres = centres.to(hwc.dtype)
    if offsets.dtype != hwc.dtype or offsets.requires_grad:
        offsets = offsets.detach().to(hwc.dtype)
    return torch.ops.deltaloco.patch_inputs(
        hwc, centres, offsets, float(length_x), float(length_y), bool(relative)
    )


# ----------------------------------------------------------------------------- the custom op


def _launch(kernel: int, hwc, centres, offsets, length_x, length_y, relative, dims, arrays) -> None:
    """Launch the forward (``kernel=0``) or backward (``1``) kernel on torch's current stream."""
    import warp as wp

    from deltaloco.models import fused_sampling_kernels

    scalar = wp.float64 if hwc.dtype == torch.float64 else wp.float32
    device, stream = _warp_device(hwc.device)
    rows, cols = hwc.shape[1], hwc.shape[2]
    params = [
        scalar(2.0 / length_x),
        scalar(2.0 / length_y),
        scalar((rows - 1) / 2),
        scalar((cols - 1) / 2),
        int(relative),
    ]
    views = [wp.from_torch(t, requires_grad=False, return_ctype=True) for t in (hwc, centres, offsets)]
    outs = [wp.from_torch(t, requires_grad=False, return_ctype=True) for t in arrays]
    wp.launch(
        fused_sampling_kernels.kernels(scalar)[kernel],
        dim=dims,
        inputs=[*views, *params, *outs],
        device=device,
        stream=stream,
        record_tape=False,
    )


_DEVICES: dict = {}


def _warp_device(device: torch.device):
    """(warp device, warp stream wrapping torch's current stream or None on the CPU), cached."""
    import warp as wp

    key = str(device)
    if key not in _DEVICES:
        wp.init()
        _DEVICES[key] = wp.device_from_torch(device)
    wp_device = _DEVICES[key]
    return wp_device, warp_stream(device)


def _outputs(
    hwc: torch.Tensor, centres: torch.Tensor, offsets: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Uninitialised ``(patch_z (B, N, Q), centre_xyz (B, N, C))``."""
    b, n = centres.shape[0], centres.shape[1]
    return hwc.new_empty(b, n, offsets.shape[0]), hwc.new_empty(b, n, hwc.shape[3])


@torch.library.custom_op("deltaloco::patch_inputs", mutates_args=())
def _patch_inputs(
    hwc: torch.Tensor,
    centres: torch.Tensor,
    offsets: torch.Tensor,
    length_x: float,
    length_y: float,
    relative: bool,
) -> tuple[torch.Tensor, torch.Tensor]:
    patch_z, centre_xyz = _outputs(hwc, centres, offsets)
    if patch_z.shape[0] * patch_z.shape[1]:
        dims = (*patch_z.shape[:2], offsets.shape[0] + 1)
        _launch(0, hwc, centres, offsets, length_x, length_y, relative, dims, (patch_z, centre_xyz))
    return patch_z, centre_xyz


@_patch_inputs.register_fake
def _(hwc, centres, offsets, length_x, length_y, relative):
    return _outputs(hwc, centres, offsets)


@torch.library.custom_op("deltaloco::patch_inputs_backward", mutates_args=())
def _patch_inputs_backward(
    grad_z: torch.Tensor,
    grad_xyz: torch.Tensor,
    hwc: torch.Tensor,
    centres: torch.Tensor,
    offsets: torch.Tensor,
    length_x: float,
    length_y: float,
    relative: bool,
) -> torch.Tensor:
    grad_centres = torch.empty_like(centres, memory_format=torch.contiguous_format)
    if grad_centres.shape[0] * grad_centres.shape[1]:
        arrays = (grad_z, grad_xyz, grad_centres)
        _launch(1, hwc, centres, offsets, length_x, length_y, relative, tuple(centres.shape[:2]), arrays)
    return grad_centres


@_patch_inputs_backward.register_fake
def _(grad_z, grad_xyz, hwc, centres, offsets, length_x, length_y, relative):
    return torch.empty_like(centres, memory_format=torch.contiguous_format)


def _setup_context(ctx, inputs, output) -> None:
    hwc, centres, offsets, length_x, length_y, relative = inputs
    if hwc.requires_grad or offsets.requires_grad:
        raise ValueError(
            "fused patch sampling differentiates w.r.t. the centres only, not the map or offsets"
        )
    ctx.save_for_backward(hwc, centres, offsets)
    ctx.args = (length_x, length_y, relative)


def _backward(ctx, grad_z, grad_xyz):
    hwc, centres, offsets = ctx.saved_tensors
    if not ctx.needs_input_grad[1]:
        return None, None, None, None, None, None
    b, n = centres.shape[0], centres.shape[1]
    grad_z = hwc.new_zeros(b, n, offsets.shape[0]) if grad_z is None else grad_z
    grad_xyz = hwc.new_zeros(b, n, hwc.shape[3]) if grad_xyz is None else grad_xyz
    grad = torch.ops.deltaloco.patch_inputs_backward(grad_z, grad_xyz, hwc, centres, offsets, *ctx.args)
    return None, grad, None, None, None, None


_patch_inputs.register_autograd(_backward, setup_context=_setup_context)
