"""One episode under a policy, rendered offscreen: the episode loop, the frame grabber and what they record.

Frames are rendered at the video frame rate from the physics state between the 2 ms control ticks (a tick callback
of `LaelapsEnvironment`), not once per 0.5 s agent step, and rendering does not change the simulation: a rendered
rollout and an unrendered one with the same seed follow the same trajectory (a test checks the qpos).

Library use (notebooks, evaluation tools; the same names import from `laelaps_dmc.rollout`):

    from laelaps_dmc import suite
    from laelaps_dmc.learning.policy import make_policy
    from laelaps_dmc.rendering.episode import render_episode
    env = suite.load("laelaps", "trot", task_kwargs={"random": 0})
    result = render_episode(env, make_policy("nominal", env), seconds=2, fps=30)
    result.frames        # (60, 240, 320, 3) uint8
    result.qpos          # (n_agent_steps + 1, nq): after reset and after every agent step
    result.metrics[-1]   # env.task.metrics after the last step
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, List, Optional, Sequence

import numpy as np

from laelaps_dmc.rendering.cameras import DEFAULT_CAMERA, resolve_camera
from laelaps_dmc.rendering.framebuffer import ensure_framebuffer, frame_size_limit

DEFAULT_FPS = 30.0
DEFAULT_WIDTH = 320
DEFAULT_HEIGHT = 240

Policy = Callable[[dict], np.ndarray]


@dataclasses.dataclass
class RolloutResult:
    """What `render_episode` returns.

    Attributes:
      frames: (n_frames, height, width, 3) uint8, or None if not rendered / not kept.
      frame_times: simulated time of each rendered frame [s] (the control tick it was rendered at).
      qpos, qvel: (n_steps + 1, nq / nv): after reset and after every agent step.
      times: (n_steps + 1,) simulated time of those rows [s].
      actions: (n_steps, 12) the actions the policy returned.
      rewards: (n_steps,).
      metrics: `env.task.metrics` (a dict copy) after every agent step.
      ended_early: True if the episode ended (fall, goal, time limit) before `seconds`.
      render_seconds: wall time spent in rendering (excluding the first render, which creates the GL context).
      n_timed_renders: number of renders `render_seconds` covers.
      camera, fps, width, height: the render settings.
    """

    frames: Optional[np.ndarray]
    frame_times: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    times: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    metrics: List[dict]
    ended_early: bool
    render_seconds: float
    n_timed_renders: int
    camera: Optional[str]
    fps: float
    width: int
    height: int

    @property
    def n_frames(self) -> int:
        return len(self.frame_times)

    @property
    def ms_per_frame(self) -> float:
        """Mean render cost per frame [ms], first (context-creating) render excluded; nan if none was timed."""
        return 1e3 * self.render_seconds / self.n_timed_renders if self.n_timed_renders else float("nan")


def _steps_for(seconds: float, control_timestep: float) -> int:
    return max(1, math.ceil(seconds / control_timestep - 1e-9))


class _FrameGrabber:
    """Tick callback that renders frame k at the first control tick at or after k / fps (within half a tick)."""

    def __init__(self, physics, camera, width, height, fps, dt_tick, shadows, wanted, n_frames, keep, on_frame, bar):
        self.physics, self.camera, self.width, self.height = physics, camera, width, height
        self.fps, self.dt_tick, self.overrides = fps, dt_tick, ({} if shadows else {"shadow": False})
        self.wanted, self.n_frames, self.keep, self.on_frame, self.bar = wanted, n_frames, keep, on_frame, bar
        self.frames: List[np.ndarray] = []
        self.times: List[float] = []
        self.next = 0
        self.render_seconds, self.n_timed = 0.0, 0
        self._camera = None

    def pending(self) -> Optional[int]:
        """Next frame index to render, or None when done."""
        if self.wanted is not None:
            return self.wanted[self.next] if self.next < len(self.wanted) else None
        return self.next if self.next < self.n_frames else None

    def _render(self) -> np.ndarray:
        first = self._camera is None
        t0 = time.perf_counter()
        if first:
            from dm_control.mujoco import engine
            ensure_framebuffer(self.physics, self.width, self.height)
            self._camera = engine.Camera(self.physics, height=self.height, width=self.width, camera_id=self.camera)
        # Copy: the camera reuses its buffer.
        frame = np.array(self._camera.render(render_flag_overrides=self.overrides), dtype=np.uint8, copy=True)
        if not first:  # the first render includes the GL context's creation
            self.render_seconds += time.perf_counter() - t0
            self.n_timed += 1
        return frame

    def __call__(self, physics):
        while (k := self.pending()) is not None and physics.time() >= k / self.fps - 0.5 * self.dt_tick:
            frame = self._render()
            if self.keep:
                self.frames.append(frame)
            self.times.append(float(physics.time()))
            if self.on_frame is not None:
                self.on_frame(k, float(physics.time()), frame)
            self.next += 1
            self.bar.update(1)


@dataclasses.dataclass
class _Trajectory:
    """qpos, qvel and time after reset and after every agent step, and each step's action, reward and metrics."""

    qpos: list = dataclasses.field(default_factory=list)
    qvel: list = dataclasses.field(default_factory=list)
    times: list = dataclasses.field(default_factory=list)
    actions: list = dataclasses.field(default_factory=list)
    rewards: list = dataclasses.field(default_factory=list)
    metrics: list = dataclasses.field(default_factory=list)

    def record_state(self, physics):
        self.qpos.append(np.array(physics.data.qpos, copy=True))
        self.qvel.append(np.array(physics.data.qvel, copy=True))
        self.times.append(float(physics.time()))

    def record_step(self, action, timestep, task):
        self.actions.append(np.array(action, copy=True))
        self.rewards.append(float(timestep.reward) if timestep.reward is not None else 0.0)
        self.metrics.append(dict(task.metrics))


def _check_render_args(physics, fps, width, height, camera):
    fps = float(fps)
    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"fps must be positive, got {fps}")
    if int(width) < 1 or int(height) < 1:
        raise ValueError(f"frame size must be positive, got width={width} height={height}")
    limit = frame_size_limit(physics)
    if limit is not None and (int(width) > limit[0] or int(height) > limit[1]):
        raise ValueError(f"frame size {width} x {height} px is too large; expected {limit[2]}")
    return fps, int(width), int(height), resolve_camera(physics, camera)


def render_episode(env, policy: Policy, seconds: Optional[float] = 2.0, fps: float = DEFAULT_FPS,
                   camera=DEFAULT_CAMERA, width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
                   progress: bool = False, render: bool = True, shadows: bool = True, keep_frames: bool = True,
                   frame_indices: Optional[Sequence[int]] = None,
                   on_frame: Optional[Callable[[int, float, np.ndarray], None]] = None) -> RolloutResult:
    """Runs one episode of `env` (from `env.reset()`) under `policy` and renders it offscreen.

    Frame k shows the physics state at time k / fps, taken at the nearest 2 ms control tick (`add_tick_callback`),
    so the video is smooth even though the agent acts only every 0.5 s. Rendering only reads the state.

    Args:
      env: a `LaelapsEnvironment` (from `laelaps_dmc.suite.load`).
      policy: callable observation dict -> action (12,); see `laelaps_dmc.learning.policy.make_policy`.
      seconds: simulated time to run [s]; rounded up to whole agent steps (0.5 s). None runs to the episode end.
        The episode may end earlier (fall, goal, time limit): then `ended_early` is True and there are fewer frames.
      fps: frames per simulated second; `round(seconds * fps)` frames at t = 0, 1/fps, ...
      camera: camera name (full, e.g. "laelaps/tracking", or short, e.g. "front"), or an index.
      width, height: frame size in pixels.
      progress: show a tqdm progress bar (over frames; over agent steps when not rendering).
      shadows: False renders without shadows: ~4x cheaper with Mesa llvmpipe (software GL), where the 4096^2
        shadow map costs most of a frame whatever its size.
      render: False runs the same rollout without rendering (`frames` None, no frame times).
      keep_frames: False does not keep the frames in memory (use `on_frame` to stream them to a writer).
      frame_indices: render only these frame indices (of the `fps` grid), e.g. for a frame strip; None renders all.
      on_frame: called as `on_frame(index, time, frame)` after each render (the frame array is not reused).

    Raises:
      ValueError: bad camera (listing the valid names), fps, size, seconds or frame indices.
    """
    task, physics = env.task, env.physics
    if seconds is not None and not (float(seconds) > 0 and math.isfinite(float(seconds))):
        raise ValueError(f"seconds must be positive, got {seconds}")
    if render:
        fps, width, height, camera = _check_render_args(physics, fps, width, height, camera)
    else:
        camera = None
    max_steps = _steps_for(float(seconds), float(task.control_timestep)) if seconds is not None else None
    horizon = float(seconds) if seconds is not None else float(getattr(env, "_time_limit", task.time_limit))
    n_frames = int(round(horizon * fps)) if render else 0
    wanted = None
    if render and frame_indices is not None:
        wanted = sorted({int(i) for i in frame_indices})
        if wanted and (wanted[0] < 0 or (seconds is not None and wanted[-1] >= n_frames)):
            raise ValueError(f"frame_indices must lie in [0, {n_frames}), got {wanted[0]}..{wanted[-1]}")

    from tqdm.auto import tqdm
    bar = tqdm(total=(len(wanted) if wanted is not None else n_frames) if render else max_steps,
               unit="frame" if render else "step", disable=not progress, desc="rendering" if render else "rollout",
               leave=False)
    timestep = env.reset()
    physics = env.physics  # reset may rebuild the Physics (composer hands out weak proxies)
    grabber = _FrameGrabber(physics, camera, width, height, fps, float(task.pv_timestep), shadows, wanted, n_frames,
                            keep_frames, on_frame, bar) if render else None
    trajectory = _Trajectory()
    trajectory.record_state(physics)
    ended_early = False
    if grabber is not None:
        env.add_tick_callback(grabber)
        grabber(physics)  # frame 0: the state after reset
    try:
        while max_steps is None or len(trajectory.actions) < max_steps:
            if grabber is not None and max_steps is None and grabber.pending() is None:
                break
            action = np.asarray(policy(timestep.observation), dtype=float)
            timestep = env.step(action)
            trajectory.record_step(action, timestep, task)
            trajectory.record_state(physics)
            if grabber is None:
                bar.update(1)
            if timestep.last():
                ended_early = max_steps is not None and len(trajectory.actions) < max_steps
                break
    finally:
        if grabber is not None:
            env.remove_tick_callback(grabber)
        bar.close()
    return _result(trajectory, grabber, ended_early, camera, fps if render else float("nan"), width, height)


def _result(trajectory: _Trajectory, grabber: Optional[_FrameGrabber], ended_early, camera, fps, width, height):
    frames = None
    if grabber is not None and grabber.keep:
        frames = np.stack(grabber.frames) if grabber.frames else np.zeros((0, height, width, 3), np.uint8)
    return RolloutResult(
        frames=frames, frame_times=np.array(grabber.times if grabber is not None else []),
        qpos=np.stack(trajectory.qpos), qvel=np.stack(trajectory.qvel), times=np.array(trajectory.times),
        actions=np.array(trajectory.actions).reshape(len(trajectory.actions), -1),
        rewards=np.array(trajectory.rewards), metrics=trajectory.metrics, ended_early=ended_early,
        render_seconds=grabber.render_seconds if grabber is not None else 0.0,
        n_timed_renders=grabber.n_timed if grabber is not None else 0, camera=camera, fps=fps, width=width,
        height=height)


def rollout(env, policy: Policy, seconds: Optional[float] = 2.0, progress: bool = False) -> RolloutResult:
    """The same rollout as `render_episode`, without rendering."""
    return render_episode(env, policy, seconds=seconds, render=False, progress=progress)
