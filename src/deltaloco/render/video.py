"""H.264 MP4 writing and reading with PyAV, and PNG contact sheets (numpy + matplotlib's image writer)."""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path

import numpy as np


class VideoWriter:
    """Write ``(H, W, 3) uint8`` RGB frames to an H.264 MP4 (yuv420p, so any player decodes it).

    Use as a context manager. ``H`` and ``W`` are fixed by the first frame; odd sizes are padded by one
    row/column (yuv420p needs even dimensions).

    Args:
        path: output ``.mp4`` file.
        fps: frames per second (positive int).
        crf: x264 constant rate factor (0 lossless .. 51 worst; 18 is visually lossless).
    """

    def __init__(self, path: str | Path, *, fps: int, crf: int = 20) -> None:
        if isinstance(fps, bool) or not isinstance(fps, int) or fps < 1:
            raise ValueError(f"fps must be a positive int, got {fps!r}")
        if not 0 <= int(crf) <= 51:
            raise ValueError(f"crf must be in [0, 51], got {crf}")
        self.path, self.fps, self.crf = Path(path), fps, int(crf)
        self._container = None
        self._stream = None
        self.frames = 0

    def __enter__(self) -> VideoWriter:
        import av

        self._container = av.open(str(self.path), mode="w")
        return self

    def write(self, frame: np.ndarray) -> None:
        """Append one RGB frame ``(H, W, 3) uint8``."""
        import av

        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frames must be (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        h, w = frame.shape[0] + frame.shape[0] % 2, frame.shape[1] + frame.shape[1] % 2
        if self._stream is None:
            self._stream = self._container.add_stream("libx264", rate=self.fps)
            self._stream.width, self._stream.height = w, h
            self._stream.pix_fmt = "yuv420p"
            self._stream.time_base = Fraction(1, self.fps)
            self._stream.options = {"crf": str(self.crf), "preset": "medium"}
        elif (h, w) != (self._stream.height, self._stream.width):
            raise ValueError(
                f"frame size {(h, w)} differs from the first frame's {(self._stream.height, self._stream.width)}"
            )
        if frame.shape[:2] != (h, w):
            frame = np.pad(frame, ((0, h - frame.shape[0]), (0, w - frame.shape[1]), (0, 0)), mode="edge")
        video_frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")
        video_frame.pts = self.frames
        for packet in self._stream.encode(video_frame):
            self._container.mux(packet)
        self.frames += 1

    def __exit__(self, *exc: object) -> None:
        if self._stream is not None:
            for packet in self._stream.encode():
                self._container.mux(packet)
        self._container.close()


def read_video(path: str | Path) -> tuple[int, float, tuple[int, int]]:
    """Decode every frame of ``path``: ``(frame count, fps, (height, width))``."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        count, shape = 0, (0, 0)
        for frame in container.decode(stream):
            count += 1
            shape = (frame.height, frame.width)
        return count, float(stream.average_rate or 0), shape


def contact_sheet(
    frames: Sequence[np.ndarray], path: str | Path, *, columns: int = 3, shrink: int = 2
) -> Path:
    """Tile ``frames`` (equal ``(H, W, 3) uint8``, each subsampled by ``shrink``) row-major into one PNG
    with 4-pixel white gutters."""
    from matplotlib import image

    if not frames:
        raise ValueError("contact_sheet needs at least one frame")
    frames = [f[:: max(1, int(shrink)), :: max(1, int(shrink))] for f in frames]
    columns = max(1, min(int(columns), len(frames)))
    rows = -(-len(frames) // columns)
    h, w, _ = frames[0].shape
    gap = 4
    sheet = np.full((rows * (h + gap) + gap, columns * (w + gap) + gap, 3), 255, np.uint8)
    for k, frame in enumerate(frames):  # a dozen thumbnails
        r, c = divmod(k, columns)
        sheet[
            gap + r * (h + gap) : gap + r * (h + gap) + h, gap + c * (w + gap) : gap + c * (w + gap) + w
        ] = frame
    path = Path(path)
    image.imsave(str(path), sheet)
    return path
