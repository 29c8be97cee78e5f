"""Headless rendering of rollouts: leg kinematics from the MJCF, a matplotlib frame renderer, H.264 video
(PyAV) and contact sheets. Used by ``python -m deltaloco.play`` (docs/export.md)."""

from deltaloco.render.kinematics import LegKinematics, quat_to_matrix
from deltaloco.render.scene import FrameState, SceneRenderer, sample_heights, shaded_terrain
from deltaloco.render.video import VideoWriter, contact_sheet, read_video

__all__ = [
    "FrameState",
    "LegKinematics",
    "SceneRenderer",
    "VideoWriter",
    "contact_sheet",
    "quat_to_matrix",
    "read_video",
    "sample_heights",
    "shaded_terrain",
]
