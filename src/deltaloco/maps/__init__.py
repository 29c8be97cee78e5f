"""Elevation-map sampling and the actor's observation noise (torch, vectorised over environments)."""

from deltaloco.maps.elevation import (
    ElevationMapSampler,
    grid_offsets,
    quat_rotate,
    quat_rotate_inverse,
    yaw_from_quat,
    yaw_quat,
)
from deltaloco.maps.noise import MapNoise, fill_missing, sample_noisy_map

__all__ = [
    "ElevationMapSampler",
    "MapNoise",
    "fill_missing",
    "grid_offsets",
    "quat_rotate",
    "quat_rotate_inverse",
    "sample_noisy_map",
    "yaw_from_quat",
    "yaw_quat",
]
