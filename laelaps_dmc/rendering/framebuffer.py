"""The offscreen framebuffer: how large a frame this OpenGL renders, and growing the model's buffer to the frame size.

`episode.render_episode` and the command check a frame size against `frame_size_limit` before an episode runs or a
file is written, so a too large one is refused with a reason instead of MuJoCo's "Offscreen framebuffer is not
complete"; `ensure_framebuffer` grows the model's buffer before the first render creates the GL context.
"""

from __future__ import annotations

import functools
from typing import Optional, Tuple

import numpy as np


@functools.lru_cache(maxsize=None)
def max_frame_size() -> Optional[Tuple[int, int]]:
    """(width, height) [px] of the largest offscreen framebuffer this OpenGL makes (GL_MAX_RENDERBUFFER_SIZE within
    GL_MAX_VIEWPORT_DIMS), from a throwaway 1x1 context (~20 ms); None when no GL context can be made (then the
    render itself reports why)."""
    try:
        from dm_control import _render
        from OpenGL import GL
        context = _render.Renderer(max_width=1, max_height=1)
    except Exception:  # no GL backend here: nothing to check against
        return None
    try:
        with context.make_current() as ctx:
            side = int(ctx.call(GL.glGetIntegerv, GL.GL_MAX_RENDERBUFFER_SIZE))
            viewport = np.ravel(ctx.call(GL.glGetIntegerv, GL.GL_MAX_VIEWPORT_DIMS))
    finally:
        context.free()
    return min(side, int(viewport[0])), min(side, int(viewport[1]))


def frame_size_limit(physics) -> Optional[Tuple[int, int, str]]:
    """(largest width, largest height [px], what that limit is) of an offscreen frame of `physics`, or None when
    `max_frame_size` knows none. The model's offscreen buffer (`vis.global_.offwidth` x `offheight`, 640 x 480 here)
    grows to the frame size before rendering, up to `max_frame_size()`; beyond it MuJoCo fails with
    "Offscreen framebuffer is not complete"."""
    limit = max_frame_size()
    if limit is None:
        return None
    glob = physics.model.vis.global_
    return (*limit, f"at most {limit[0]} x {limit[1]} px, the largest offscreen framebuffer this OpenGL makes (the "
                    f"model's offscreen buffer, {glob.offwidth} x {glob.offheight} px, grows to the frame size up to "
                    "that)")


def ensure_framebuffer(physics, width: int, height: int):
    """Grows the offscreen framebuffer (visual only; no effect on the simulation) before the GL context exists."""
    glob = physics.model.vis.global_
    if width > glob.offwidth:
        glob.offwidth = width
    if height > glob.offheight:
        glob.offheight = height
