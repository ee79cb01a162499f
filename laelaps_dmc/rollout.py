"""Offscreen rollouts, dm_control.viewer-style: one episode rendered to a video and/or a frame strip.

    python -m laelaps_dmc.rollout --task trot_energy --policy nominal --seconds 4 --output trot.mp4
    python -m laelaps_dmc.rollout --seconds 2 --frames docs/nominal_trot.png --strip-count 6 --width 320 --height 240

Rendering is offscreen with `MUJOCO_GL=egl` (set here when unset, before dm_control is imported), so it works with
no display. Frames are rendered at the video frame rate from the physics state between the 2 ms control ticks (a
tick callback of `LaelapsEnvironment`), not once per 0.5 s agent step, and rendering does not change the
simulation: a rendered rollout and an unrendered one with the same seed follow the same trajectory (a test checks
the qpos).

Library use (notebooks, evaluation tools):

    from laelaps_dmc import suite
    from laelaps_dmc.policy import make_policy
    from laelaps_dmc.rollout import render_episode
    env = suite.load("laelaps", "trot", task_kwargs={"random": 0})
    result = render_episode(env, make_policy("nominal", env), seconds=2, fps=30)
    result.frames        # (60, 240, 320, 3) uint8
    result.qpos          # (n_agent_steps + 1, nq): after reset and after every agent step
    result.metrics[-1]   # env.task.metrics after the last step

Outputs: MP4 through imageio's ffmpeg plugin (imageio-ffmpeg, libx264), GIF through imageio's pillow plugin (no
ffmpeg), the strip as one PNG of `--strip-count` evenly spaced frames side by side.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before dm_control picks a GL backend (glfw fails headless)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Callable, List, Optional, Sequence  # noqa: E402

import numpy as np  # noqa: E402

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


def _ensure_framebuffer(physics, width: int, height: int):
    """Grows the offscreen framebuffer (visual only; no effect on the simulation) before the GL context exists."""
    glob = physics.model.vis.global_
    if width > glob.offwidth:
        glob.offwidth = width
    if height > glob.offheight:
        glob.offheight = height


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
      policy: callable observation dict -> action (12,); see `make_policy`.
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

    Returns:
      A `RolloutResult`.

    Raises:
      ValueError: bad camera (listing the valid names), fps, size or seconds.
    """
    task = env.task
    physics = env.physics
    dt_control = float(task.control_timestep)
    dt_tick = float(task.pv_timestep)
    if seconds is not None:
        seconds = float(seconds)
        if not (seconds > 0 and math.isfinite(seconds)):
            raise ValueError(f"seconds must be positive, got {seconds}")
    if render:
        fps = float(fps)
        if not (fps > 0 and math.isfinite(fps)):
            raise ValueError(f"fps must be positive, got {fps}")
        if int(width) < 1 or int(height) < 1:
            raise ValueError(f"frame size must be positive, got width={width} height={height}")
        width, height = int(width), int(height)
        camera = resolve_camera(physics, camera)
    else:
        camera = None

    max_steps = _steps_for(seconds, dt_control) if seconds is not None else None
    horizon = seconds if seconds is not None else float(getattr(env, "_time_limit", task.time_limit))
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

    frames: List[np.ndarray] = []
    frame_times: List[float] = []
    state = {"next": 0, "timed": 0.0, "n_timed": 0, "first": True}
    cam = None

    def pending():
        """Next frame index to render, or None when done."""
        k = state["next"]
        if wanted is not None:
            return wanted[k] if k < len(wanted) else None
        return k if k < n_frames else None

    def grab(p):
        nonlocal cam
        while True:
            k = pending()
            if k is None:
                return
            # Render at the nearest tick to k / fps (ticks come every dt_tick).
            if p.time() < k / fps - 0.5 * dt_tick:
                return
            t0 = time.perf_counter()
            if cam is None:
                from dm_control.mujoco import engine
                _ensure_framebuffer(physics, width, height)
                cam = engine.Camera(physics, height=height, width=width, camera_id=camera)
            overrides = {} if shadows else {"shadow": False}
            # Copy: the camera reuses its buffer.
            frame = np.array(cam.render(render_flag_overrides=overrides), dtype=np.uint8, copy=True)
            elapsed = time.perf_counter() - t0
            if state["first"]:
                state["first"] = False  # includes GL context creation
            else:
                state["timed"] += elapsed
                state["n_timed"] += 1
            if keep_frames:
                frames.append(frame)
            frame_times.append(float(p.time()))
            if on_frame is not None:
                on_frame(k, float(p.time()), frame)
            state["next"] += 1
            bar.update(1)

    timestep = env.reset()
    physics = env.physics  # reset may rebuild the Physics (composer hands out weak proxies)
    qpos, qvel, times, actions, rewards, metrics = [], [], [], [], [], []

    def record():
        qpos.append(np.array(physics.data.qpos, copy=True))
        qvel.append(np.array(physics.data.qvel, copy=True))
        times.append(float(physics.time()))

    record()
    steps = 0
    ended_early = False
    if render:
        env.add_tick_callback(grab)
    try:
        if render:
            grab(physics)  # frame 0: the state after reset
        while max_steps is None or steps < max_steps:
            if render and max_steps is None and pending() is None:
                break
            action = np.asarray(policy(timestep.observation), dtype=float)
            timestep = env.step(action)
            steps += 1
            actions.append(np.array(action, copy=True))
            rewards.append(float(timestep.reward) if timestep.reward is not None else float("nan"))
            metrics.append(dict(task.metrics))
            record()
            if not render:
                bar.update(1)
            if timestep.last():
                ended_early = max_steps is not None and steps < max_steps
                break
    finally:
        if render:
            env.remove_tick_callback(grab)
        bar.close()

    if render and keep_frames:
        frame_array = np.stack(frames) if frames else np.zeros((0, height, width, 3), np.uint8)
    else:
        frame_array = None
    return RolloutResult(
        frames=frame_array, frame_times=np.array(frame_times), qpos=np.stack(qpos), qvel=np.stack(qvel),
        times=np.array(times), actions=np.array(actions).reshape(len(actions), -1), rewards=np.array(rewards),
        metrics=metrics, ended_early=ended_early, render_seconds=state["timed"], n_timed_renders=state["n_timed"],
        camera=camera, fps=fps if render else float("nan"), width=width, height=height)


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
            iio.imwrite(self.path, np.stack(self._gif_frames), extension=".gif", plugin="pillow",
                        duration=gif_durations_ms(len(self._gif_frames), self.fps), loop=0)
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


_SUMMARY_METRICS = ("episode_distance", "episode_energy_total", "cost_of_transport", "lateral_position", "fallen",
                    "success")


def build_parser() -> argparse.ArgumentParser:
    from laelaps_dmc import suite
    parser = argparse.ArgumentParser(
        prog="python -m laelaps_dmc.rollout",
        description="Run one Laelaps II episode and render it offscreen (MUJOCO_GL=egl) to a video and/or a strip.")
    tasks = ", ".join(suite.TASKS_BY_DOMAIN["laelaps"])
    parser.add_argument("--task", default="trot", help=f"task name; one of {tasks}")
    parser.add_argument("--policy", default="nominal", help="nominal (constant trotting action), random (seeded), "
                        "or the path of a trained policy file")
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds (rounded up to 0.5 s steps)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the environment and the random policy")
    parser.add_argument("--output", help="video file, .mp4 (ffmpeg) or .gif (no ffmpeg); default rollout.mp4 when "
                        "--frames is not given either")
    parser.add_argument("--frames", help="write a PNG strip of --strip-count evenly spaced frames")
    parser.add_argument("--strip-count", type=int, default=6, help="frames in the --frames strip")
    parser.add_argument("--camera", default=DEFAULT_CAMERA, help="camera name, e.g. laelaps/tracking (side, default), "
                        "laelaps/front, laelaps/egocentric, top_camera")
    parser.add_argument("--width", type=int, default=DEFAULT_WIDTH)
    parser.add_argument("--height", type=int, default=DEFAULT_HEIGHT)
    parser.add_argument("--fps", type=float, default=DEFAULT_FPS, help="frames per simulated second")
    parser.add_argument("--no-shadows", action="store_true", help="render without shadows (~4x faster in software GL)")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from laelaps_dmc import suite

    output = args.output
    if output is None and args.frames is None:
        output = "rollout.mp4"
    try:
        if output is not None:
            _video_format(output)
        if args.frames is not None and os.path.splitext(args.frames)[1].lower() != ".png":
            raise ValueError(f"--frames {args.frames!r}: the strip is a PNG; give a name ending in .png")
        if args.seconds <= 0 or args.fps <= 0 or args.width < 1 or args.height < 1 or args.strip_count < 1:
            raise ValueError("--seconds, --fps, --width, --height and --strip-count must be positive")
        env = suite.load("laelaps", args.task, task_kwargs={"random": args.seed})
        camera = resolve_camera(env.physics, args.camera)
        from laelaps_dmc.policy import make_policy
        policy = make_policy(args.policy, env, seed=args.seed)
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        parser.error(str(e))  # exits with status 2

    n_frames = int(round(args.seconds * args.fps))
    strip_at = strip_indices(n_frames, args.strip_count) if args.frames else []
    strip_frames = {}
    writer = VideoWriter(output, args.fps) if output else None

    def on_frame(index, t, frame):
        if writer is not None:
            writer.append(frame)
        if index in strip_at:
            strip_frames[index] = frame

    try:
        result = render_episode(env, policy, seconds=args.seconds, fps=args.fps, camera=camera, width=args.width,
                                height=args.height, progress=not args.no_progress, shadows=not args.no_shadows,
                                keep_frames=False, frame_indices=None if writer is not None else strip_at,
                                on_frame=on_frame)
    finally:
        if writer is not None and (writer.n_frames or writer.format == ".mp4"):
            writer.close()
    if writer is not None:
        print(f"wrote {output}: {writer.n_frames} frames, {args.width}x{args.height} at {args.fps:g} fps, "
              f"camera {camera}")
    if args.frames:
        picked = [strip_frames[i] for i in strip_at if i in strip_frames]
        write_png(args.frames, make_strip(picked))
        print(f"wrote {args.frames}: {len(picked)} frames at t = "
              + ", ".join(f"{i / args.fps:.2f}" for i in strip_at if i in strip_frames) + " s")
    if result.ended_early:
        print(f"note: the episode ended at t = {result.times[-1]:.1f} s, before --seconds {args.seconds:g}",
              file=sys.stderr)
    print(f"render cost: {result.ms_per_frame:.1f} ms per frame ({result.n_timed_renders} timed renders)")
    if result.metrics:
        last = result.metrics[-1]
        print("metrics after the last step: " + ", ".join(f"{k}={last[k]:.4g}" for k in _SUMMARY_METRICS
                                                           if k in last))
    return 0


if __name__ == "__main__":
    sys.exit(main())
