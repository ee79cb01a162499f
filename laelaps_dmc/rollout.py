"""Offscreen rollouts, dm_control.viewer-style: one episode rendered to a video and/or a frame strip.

    python -m laelaps_dmc.rollout --task trot_energy --policy nominal --seconds 4 --output trot.mp4
    python -m laelaps_dmc.rollout --seconds 2 --frames docs/nominal_trot.png --strip_count 6 --width 320 --height 240

Rendering is offscreen with `MUJOCO_GL=egl` (set here when unset, before dm_control is imported), so it works with
no display. Frames are rendered at the video frame rate from the physics state between the 2 ms control ticks (a
tick callback of `LaelapsEnvironment`), not once per 0.5 s agent step, and rendering does not change the
simulation: a rendered rollout and an unrendered one with the same seed follow the same trajectory (a test checks
the qpos).

Library use (notebooks, evaluation tools):

    from laelaps_dmc import suite
    from laelaps_dmc.learning.policy import make_policy
    from laelaps_dmc.rollout import render_episode
    env = suite.load("laelaps", "trot", task_kwargs={"random": 0})
    result = render_episode(env, make_policy("nominal", env), seconds=2, fps=30)
    result.frames        # (60, 240, 320, 3) uint8
    result.qpos          # (n_agent_steps + 1, nq): after reset and after every agent step
    result.metrics[-1]   # env.task.metrics after the last step

Outputs: MP4 through imageio's ffmpeg plugin (imageio-ffmpeg, libx264), GIF through imageio's pillow plugin (no
ffmpeg), the strip as one PNG of `--strip_count` evenly spaced frames side by side.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before dm_control picks a GL backend (glfw fails headless)

import dataclasses  # noqa: E402
import functools  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Callable, List, Optional, Sequence, Tuple  # noqa: E402

import numpy as np  # noqa: E402
from absl import flags  # noqa: E402

from laelaps_dmc import cli  # noqa: E402

#: The default camera: the robot's side camera that tracks the trunk.
DEFAULT_CAMERA = "laelaps/tracking"
DEFAULT_FPS = 30.0
DEFAULT_WIDTH = 320
DEFAULT_HEIGHT = 240
VIDEO_SUFFIXES = (".mp4", ".gif")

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


# ----------------------------------------------------------------------------------------------------- cameras


def camera_names(physics) -> List[str]:
    """The model's named cameras, in index order."""
    return [physics.model.id2name(i, "camera") for i in range(physics.model.ncam)]


def resolve_camera(physics, camera) -> str:
    """The full camera name for `camera` (a full name, a unique short name such as "tracking", or an index).

    Raises:
      ValueError: naming the bad camera and listing the valid names.
    """
    names = camera_names(physics)
    if isinstance(camera, str) and camera.strip().isdigit():  # "--camera 1" on the command line
        camera = int(camera)
    if isinstance(camera, (int, np.integer)) and not isinstance(camera, bool):
        if 0 <= camera < len(names):
            return names[camera]
    elif isinstance(camera, str):
        if camera in names:
            return camera
        short = [n for n in names if n.split("/")[-1] == camera]
        if len(short) == 1:
            return short[0]
    raise ValueError(f"unknown camera {camera!r}; valid cameras: {', '.join(names)}")


# --------------------------------------------------------------------------------------------------- rendering


def _steps_for(seconds: float, control_timestep: float) -> int:
    return max(1, math.ceil(seconds / control_timestep - 1e-9))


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


def _ensure_framebuffer(physics, width: int, height: int):
    """Grows the offscreen framebuffer (visual only; no effect on the simulation) before the GL context exists."""
    glob = physics.model.vis.global_
    if width > glob.offwidth:
        glob.offwidth = width
    if height > glob.offheight:
        glob.offheight = height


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
            _ensure_framebuffer(self.physics, self.width, self.height)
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


# ------------------------------------------------------------------------------------------------------ writers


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


# ---------------------------------------------------------------------------------------------------------- CLI


def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    flags.DEFINE_string("task", "trot", "task name (laelaps_dmc.suite)", flag_values=fv)
    flags.DEFINE_string("policy", "nominal", "nominal (constant trotting action), random (seeded), "
                        "constant:PATH.json, or the path of a trained policy.pt", flag_values=fv)
    flags.DEFINE_float("seconds", 4.0, "simulated seconds (rounded up to 0.5 s agent steps)", flag_values=fv)
    flags.DEFINE_integer("seed", 0, "seed of the environment and the random policy", flag_values=fv)
    flags.DEFINE_string("task_kwargs", "{}", "JSON object of suite.load task_kwargs, e.g. '{\"belt_speed\": 0.3}'",
                        flag_values=fv)
    flags.DEFINE_string("output", None, "video file, .mp4 (ffmpeg) or .gif (no ffmpeg); default rollout.mp4 when "
                        "--frames is not given either", flag_values=fv)
    flags.DEFINE_string("frames", None, "write a PNG strip of --strip_count evenly spaced frames", flag_values=fv)
    flags.DEFINE_integer("strip_count", 6, "frames in the --frames strip", flag_values=fv)
    flags.DEFINE_string("camera", DEFAULT_CAMERA, "camera name (laelaps/tracking: side, default; laelaps/front, "
                        "laelaps/egocentric, top_camera), a unique short name (front) or an index", flag_values=fv)
    flags.DEFINE_integer("width", DEFAULT_WIDTH, "frame width [px]", flag_values=fv)
    flags.DEFINE_integer("height", DEFAULT_HEIGHT, "frame height [px]", flag_values=fv)
    flags.DEFINE_float("fps", DEFAULT_FPS, "frames per simulated second", flag_values=fv)
    flags.DEFINE_bool("shadows", True, "render shadows (--noshadows is ~4x faster in software GL)", flag_values=fv)
    flags.DEFINE_bool("progress", True, "show a tqdm progress bar", flag_values=fv)


def _check_flags(f):
    from laelaps_dmc import suite
    tasks = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
    cli.check(f.task in tasks, "task", f.task, f"one of {list(tasks)}")
    for name in ("seconds", "fps", "width", "height", "strip_count"):
        cli.check(f[name].value > 0, name, f[name].value, "a positive number")
    if f.output is not None:
        cli.check(os.path.splitext(f.output)[1].lower() in VIDEO_SUFFIXES, "output", f.output,
                  "a file name ending in .mp4 or .gif")
    if f.frames is not None:
        cli.check(os.path.splitext(f.frames)[1].lower() == ".png", "frames", f.frames, "a file name ending in .png")


def summary_line(task_metrics) -> str:
    """The episode's numbers after the last step, named and with units from the metric schema."""
    from laelaps_dmc.env import metrics as metrics_lib
    record = metrics_lib.episode_record(task_metrics, 0.0, 0)
    parts = []
    for name in ("distance", "energy_total", "cost_of_transport", "speed", "max_abs_yaw", "lateral_position",
                 "success", "fallen"):
        value, unit = record[name], metrics_lib.describe(name).unit
        text = "undefined" if value is None else (str(value) if isinstance(value, bool) else f"{value:.4g}")
        parts.append(f"{name}={text}" + (f" {unit}" if unit not in ("1", "bool") and value is not None else ""))
    return ", ".join(parts)


def run(f) -> int:
    """The tool on parsed flag values `f`."""
    from laelaps_dmc.learning import policy as policy_lib
    from laelaps_dmc import suite
    _check_flags(f)
    output = f.output if (f.output is not None or f.frames is not None) else "rollout.mp4"
    task_kwargs = {"random": f.seed, **cli.json_dict("task_kwargs", f.task_kwargs)}
    env = suite.load("laelaps", f.task, task_kwargs=task_kwargs)
    limit = frame_size_limit(env.physics)
    for i, name in enumerate(("width", "height")):  # before any file is written
        cli.check(limit is None or f[name].value <= limit[i], name, f[name].value, limit and limit[2])
    camera = resolve_camera(env.physics, f.camera)
    policy = policy_lib.make_policy(f.policy, env, seed=f.seed)
    n_frames = int(round(f.seconds * f.fps))
    strip_at = strip_indices(n_frames, f.strip_count) if f.frames else []
    strip_frames = {}
    for name, path in (("output", output), ("frames", f.frames)):
        if path:
            cli.output_file(name, path)
    writer = VideoWriter(output, f.fps) if output else None

    def on_frame(index, t, frame):
        if writer is not None:
            writer.append(frame)
        if index in strip_at:
            strip_frames[index] = frame

    try:
        result = render_episode(env, policy, seconds=f.seconds, fps=f.fps, camera=camera, width=f.width,
                                height=f.height, progress=f.progress, shadows=f.shadows, keep_frames=False,
                                frame_indices=None if writer is not None else strip_at, on_frame=on_frame)
    finally:
        if writer is not None and (writer.n_frames or writer.format == ".mp4"):
            writer.close()
    if writer is not None:
        print(f"wrote {output}: {writer.n_frames} frames, {f.width}x{f.height} at {f.fps:g} fps, camera {camera}")
    if f.frames:
        picked = [strip_frames[i] for i in strip_at if i in strip_frames]
        write_png(f.frames, make_strip(picked))
        print(f"wrote {f.frames}: {len(picked)} frames at t = "
              + ", ".join(f"{i / f.fps:.2f}" for i in strip_at if i in strip_frames) + " s")
    if result.ended_early:
        print(f"note: the episode ended at t = {result.times[-1]:.1f} s, before --seconds {f.seconds:g}",
              file=sys.stderr)
    print(f"render cost: {result.ms_per_frame:.1f} ms per frame ({result.n_timed_renders} timed renders)")
    if result.metrics:
        print("after the last step: " + summary_line(result.metrics[-1]))
    return 0


if __name__ == "__main__":
    cli.run_tool(define_flags, run)
