"""Offscreen rollouts, dm_control.viewer-style: one episode rendered to a video and/or a frame strip.

    python -m laelaps_dmc.rollout --task trot_energy --policy nominal --seconds 4 --output trot.mp4
    python -m laelaps_dmc.rollout --seconds 2 --frames docs/nominal_trot.png --strip_count 6 --width 320 --height 240

Rendering is offscreen with `MUJOCO_GL=egl` (set here when unset, before dm_control is imported), so it works with
no display. Frames are rendered at the video frame rate from the physics state between the 2 ms control ticks, and
rendering does not change the simulation (`laelaps_dmc.rendering.episode`).

This module is the command (its flags and `run`). The library lives in `laelaps_dmc.rendering` and its names are
re-exported here, so `from laelaps_dmc.rollout import render_episode` (or `rollout`, `RolloutResult`, `VideoWriter`,
...) keeps working:

    from laelaps_dmc import suite
    from laelaps_dmc.learning.policy import make_policy
    from laelaps_dmc.rollout import render_episode
    env = suite.load("laelaps", "trot", task_kwargs={"random": 0})
    result = render_episode(env, make_policy("nominal", env), seconds=2, fps=30)
    result.frames        # (60, 240, 320, 3) uint8

Outputs: MP4 through imageio's ffmpeg plugin (imageio-ffmpeg, libx264), GIF through imageio's pillow plugin (no
ffmpeg), the strip as one PNG of `--strip_count` evenly spaced frames side by side (`laelaps_dmc.rendering.writers`).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before dm_control picks a GL backend (glfw fails headless)

import sys  # noqa: E402

from absl import flags  # noqa: E402

from laelaps_dmc import cli  # noqa: E402
# The library, re-exported: other modules and the tests import these names from here, and `run` looks them up in
# this module's namespace (a patch of `rollout.render_episode` still reaches the command).
from laelaps_dmc.rendering.cameras import DEFAULT_CAMERA, camera_names, resolve_camera  # noqa: E402,F401
from laelaps_dmc.rendering.episode import (  # noqa: E402,F401
    DEFAULT_FPS, DEFAULT_HEIGHT, DEFAULT_WIDTH, Policy, RolloutResult, render_episode, rollout)
from laelaps_dmc.rendering.framebuffer import frame_size_limit, max_frame_size  # noqa: E402,F401
from laelaps_dmc.rendering.writers import (  # noqa: E402,F401
    VIDEO_SUFFIXES, VideoWriter, gif_durations_ms, make_strip, strip_indices, write_png, write_video)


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
