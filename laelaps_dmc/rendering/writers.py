"""Writers of rendered frames: a PNG strip of evenly spaced frames, and a video streamed to an MP4 or a GIF.

MP4 goes through imageio's ffmpeg plugin (imageio-ffmpeg, libx264), GIF through imageio's pillow plugin (no ffmpeg),
the strip as one PNG of evenly spaced frames side by side.
"""

from __future__ import annotations

import os
from typing import List, Sequence

import numpy as np

VIDEO_SUFFIXES = (".mp4", ".gif")


def strip_indices(n_frames: int, count: int) -> List[int]:
    """`count` evenly spaced frame indices in [0, n_frames), first and last included."""
    if count < 1:
        raise ValueError(f"strip count must be >= 1, got {count}")
    if n_frames < 1:
        return []
    count = min(count, n_frames)
    return [int(i) for i in np.round(np.linspace(0, n_frames - 1, count)).astype(int)]


def make_strip(frames: Sequence[np.ndarray]) -> np.ndarray:
    """Frames side by side: (height, len(frames) * width, 3)."""
    if len(frames) == 0:
        raise ValueError("no frames for the strip (the episode ended before the first frame?)")
    return np.concatenate(list(frames), axis=1)


def write_png(path, image: np.ndarray):
    import imageio.v3 as iio
    _make_parent(path)
    iio.imwrite(path, image, extension=".png", optimize=True)


def _make_parent(path):
    parent = os.path.dirname(os.fspath(path))
    if parent:
        os.makedirs(parent, exist_ok=True)


def _video_format(path) -> str:
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"unsupported video file {os.fspath(path)!r}: the name must end in .mp4 or .gif")
    return suffix


def gif_durations_ms(n_frames: int, fps: float) -> List[int]:
    """Per-frame GIF durations [ms]: GIF stores 10 ms units, so round the cumulative times, not each frame's."""
    ends = np.round(np.arange(n_frames + 1) / fps * 100).astype(int) * 10
    return [int(d) for d in np.diff(ends)]


class VideoWriter:
    """Streams frames to an MP4 (imageio-ffmpeg, libx264) or a GIF (imageio's pillow plugin, no ffmpeg).

    GIFs are buffered and written on `close` (pillow writes all frames at once); pillow merges consecutive identical
    frames into one longer frame, so a GIF of a motionless scene has fewer frames than `seconds * fps`.
    """

    def __init__(self, path, fps: float, quality: float = 7.0):
        self.path = os.fspath(path)
        self.fps = float(fps)
        self.format = _video_format(self.path)
        self.n_frames = 0
        self._gif_frames: List[np.ndarray] = []
        self._writer = None
        _make_parent(self.path)
        if self.format == ".mp4":
            import imageio.v2 as imageio
            # macro_block_size=2: yuv420p needs even sizes; other sizes are padded up by ffmpeg (with a warning).
            self._writer = imageio.get_writer(self.path, format="FFMPEG", mode="I", fps=self.fps, codec="libx264",
                                              quality=quality, pixelformat="yuv420p", macro_block_size=2)

    def append(self, frame: np.ndarray):
        if self._writer is not None:
            self._writer.append_data(frame)
        else:
            self._gif_frames.append(frame)
        self.n_frames += 1

    def close(self):
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        elif self.format == ".gif":
            if not self._gif_frames:
                raise ValueError(f"no frames to write to {self.path!r}")
            import imageio.v3 as iio
            durations = gif_durations_ms(len(self._gif_frames), self.fps)
            # pillow takes one frame's duration as a number only (a list fails with a TypeError).
            iio.imwrite(self.path, np.stack(self._gif_frames), extension=".gif", plugin="pillow",
                        duration=durations if len(durations) > 1 else durations[0], loop=0)
            self._gif_frames = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_video(path, frames: Sequence[np.ndarray], fps: float):
    """Writes `frames` to `path` (.mp4 or .gif)."""
    with VideoWriter(path, fps) as writer:
        for frame in frames:
            writer.append(frame)
