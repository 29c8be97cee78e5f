"""Building blocks shared by the terrain encoders: map-shape validation, MLPs, activations, RMSNorm."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import nn

from deltaloco.obs_layout import PROPRIO_DIM

ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {
    "elu": nn.ELU,
    "relu": nn.ReLU,
    "gelu": nn.GELU,
    "silu": nn.SiLU,
    "tanh": nn.Tanh,
}


def activation_factory(name: str) -> Callable[[], nn.Module]:
    """Module constructor for an activation name; ``ValueError`` lists the valid names."""
    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; valid values: {sorted(ACTIVATIONS)}") from None


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int, activation: str, *, final_activation: bool = False):
    """``in_dim -> hidden[0] -> ... -> out_dim`` with ``activation`` between layers (not after the last
    one unless ``final_activation``). ``hidden=()`` gives a single ``nn.Linear``."""
    act = activation_factory(activation)
    dims = [in_dim, *hidden, out_dim]
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(dims) - 2 or final_activation:
            layers.append(act())
    return nn.Sequential(*layers)


def rms_norm(x: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Non-affine RMS normalisation over the last dimension (no learned gain)."""
    return x * torch.rsqrt(x.pow(2).mean(dim=-1, keepdim=True) + eps)


def check_positive_int(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive int (valid values: 1, 2, ...), got {value!r}")


def check_hidden(name: str, value: Sequence[int]) -> tuple[int, ...]:
    """Hidden-layer widths as a tuple; accepts lists from Hydra (ListConfig)."""
    dims = tuple(value)
    for d in dims:
        check_positive_int(f"{name} entry", d)
    return dims


@dataclass(frozen=True)
class MapGeometry:
    """The regular elevation-map grid: ``rows`` (H) along base x, ``cols`` (W) along base y, centred on
    the base, spanning ``[-length_x/2, length_x/2] x [-length_y/2, length_y/2]`` [m]."""

    rows: int
    cols: int
    length_x: float
    length_y: float

    def __post_init__(self) -> None:
        for name in ("rows", "cols"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 2:
                raise ValueError(f"map_{name} must be an int >= 2 (valid values: 2, 3, ...), got {value!r}")
        for name in ("length_x", "length_y"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"map_{name} must be a positive length in metres, got {value!r}")

    @property
    def cells(self) -> int:
        return self.rows * self.cols

    def check(self, proprio: torch.Tensor, elevation_map: torch.Tensor) -> None:
        """Raise ``ValueError`` if the inputs are not ``(B, 48)`` and ``(B, rows, cols, 3)``.

        Skipped while tracing/exporting, where shapes are symbolic and the check would be baked in."""
        if torch.jit.is_tracing() or torch.compiler.is_compiling():
            return
        if proprio.dim() != 2 or proprio.shape[1] != PROPRIO_DIM:
            raise ValueError(f"proprio must be (B, {PROPRIO_DIM}), got {tuple(proprio.shape)}")
        expected = (proprio.shape[0], self.rows, self.cols, 3)
        if tuple(elevation_map.shape) != expected:
            raise ValueError(
                f"elevation_map must be (B, H, W, 3) = {expected}, got {tuple(elevation_map.shape)}"
            )
