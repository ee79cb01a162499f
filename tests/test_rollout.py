"""Offscreen rollouts: videos, strips, render-invariance of the trajectory, clear errors.

Small sizes (64x48, 1 s at 10-30 fps, some without shadows) because the CI renders with Mesa llvmpipe on 2 cores.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v3 as iio  # noqa: E402
import imageio_ffmpeg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from absl import flags  # noqa: E402

from laelaps_dmc import cli  # noqa: E402
from laelaps_dmc.learning import policy as policy_lib  # noqa: E402
from laelaps_dmc import rollout, suite  # noqa: E402

W, H = 64, 48


def _cli(*args):
    """The rollout command in this process: its flags parsed into a fresh FlagValues, then `rollout.run`."""
    fv = flags.FlagValues()
    rollout.define_flags(fv)
    fv(["rollout", *args])
    return rollout.run(fv)


def _env(seed=0, task="trot", **environment_kwargs):
    return suite.load("laelaps", task, task_kwargs={"random": seed}, environment_kwargs=environment_kwargs)


@pytest.fixture(scope="module")
def nominal_1s():
    """A rendered 1 s nominal rollout at 30 fps (kept frames), shared by several tests."""
    env = _env(seed=3)
    return rollout.render_episode(env, policy_lib.nominal_policy(env), seconds=1.0, fps=30, width=W, height=H)


def test_frames_at_video_rate_between_agent_steps(nominal_1s):
    r = nominal_1s
    assert r.frames.shape == (30, H, W, 3) and r.frames.dtype == np.uint8
    # Frame k at the control tick nearest k / fps (ticks every 2 ms), not once per 0.5 s agent step.
    np.testing.assert_allclose(r.frame_times, np.arange(30) / 30, atol=0.001 + 1e-9)
    assert len(r.times) == 3  # reset + 2 agent steps of 0.5 s
    assert not r.ended_early and len(r.metrics) == 2 and "distance" in r.metrics[-1]
    # The picture changes between agent steps (the gait is animated) and the robot is in view (not a blank frame).
    assert np.abs(np.diff(r.frames[:15].astype(int), axis=0)).sum(axis=(1, 2, 3)).min() > 0
    assert r.frames[0].std() > 5
    assert r.ms_per_frame > 0


def test_mp4_and_gif_have_seconds_times_fps_frames(tmp_path, nominal_1s):
    mp4, gif = tmp_path / "out.mp4", tmp_path / "out.gif"
    rollout.write_video(mp4, nominal_1s.frames, fps=30)
    rollout.write_video(gif, nominal_1s.frames, fps=30)
    n_frames, secs = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert n_frames == 30 and secs == pytest.approx(1.0, abs=0.05)
    gif_frames = iio.imread(gif, index=None)
    assert gif_frames.shape == (30, H, W, 3)
    # GIF stores 10 ms units: per-frame durations alternate 30/40 ms so the total stays 1 s.
    assert sum(rollout.gif_durations_ms(30, 30)) == 1000


def test_cli_writes_mp4_gif_and_strip(tmp_path, capsys):
    mp4, gif, strip = tmp_path / "a.mp4", tmp_path / "b.gif", tmp_path / "sub" / "strip.png"
    common = ["--seconds", "1", "--fps", "10", "--width", str(W), "--height", str(H), "--noprogress"]
    assert _cli(*common, "--output", str(mp4), "--frames", str(strip), "--strip_count", "4") == 0
    assert imageio_ffmpeg.count_frames_and_secs(str(mp4))[0] == 10
    assert iio.imread(strip).shape == (H, 4 * W, 3)
    assert _cli(*common, "--output", str(gif), "--policy", "random", "--seed", "1", "--noshadows",
                "--camera", "front") == 0
    assert iio.imread(gif, index=None).shape[0] == 10
    out = capsys.readouterr().out
    assert "ms per frame" in out and "laelaps/front" in out and "distance=" in out and " m," in out


def test_strip_only_renders_just_the_strip_frames(tmp_path):
    strip = tmp_path / "strip.png"
    assert _cli("--seconds", "1", "--width", str(W), "--height", str(H), "--frames", str(strip),
                "--strip_count", "3", "--noprogress", "--noshadows") == 0
    assert iio.imread(strip).shape == (H, 3 * W, 3)
    assert rollout.strip_indices(30, 3) == [0, 14, 29]
    assert rollout.strip_indices(4, 6) == [0, 1, 2, 3]


@pytest.mark.parametrize("policy", ["nominal", "random"])
def test_rendering_does_not_change_the_trajectory(policy):
    env_a, env_b = _env(seed=7), _env(seed=7)
    rendered = rollout.render_episode(env_a, policy_lib.make_policy(policy, env_a, seed=5), seconds=1.0, fps=20,
                                      width=W, height=H, shadows=False)
    plain = rollout.rollout(env_b, policy_lib.make_policy(policy, env_b, seed=5), seconds=1.0)
    assert rendered.frames.shape[0] == 20 and plain.frames is None
    np.testing.assert_array_equal(rendered.actions, plain.actions)
    np.testing.assert_array_equal(rendered.qpos, plain.qpos)  # bit for bit
    np.testing.assert_array_equal(rendered.qvel, plain.qvel)
    np.testing.assert_array_equal(rendered.rewards, plain.rewards)


def test_rendering_on_the_per_substep_path_matches_too():
    env_a, env_b = _env(seed=2, fast_path=False), _env(seed=2)
    rendered = rollout.render_episode(env_a, policy_lib.nominal_policy(env_a), seconds=0.5, fps=10, width=W,
                                      height=H, shadows=False)
    plain = rollout.rollout(env_b, policy_lib.nominal_policy(env_b), seconds=0.5)
    assert rendered.frames.shape[0] == 5
    np.testing.assert_array_equal(rendered.qpos, plain.qpos)


def test_camera_names_and_unknown_camera():
    env = _env()
    names = rollout.camera_names(env.physics)
    assert {"laelaps/tracking", "laelaps/front", "top_camera"} <= set(names)
    assert rollout.resolve_camera(env.physics, "front") == "laelaps/front"
    assert rollout.resolve_camera(env.physics, "laelaps/tracking") == rollout.DEFAULT_CAMERA
    with pytest.raises(ValueError, match=r"unknown camera 'side_cam'; valid cameras: ") as error:
        rollout.render_episode(env, policy_lib.nominal_policy(env), seconds=0.5, camera="side_cam")
    assert all(name in str(error.value) for name in names)


def test_cli_unknown_camera_lists_valid_names(tmp_path):
    with pytest.raises(ValueError) as error:
        _cli("--camera", "nope", "--output", str(tmp_path / "unused.mp4"))
    assert "unknown camera 'nope'" in str(error.value) and "laelaps/tracking" in str(error.value)
    assert not (tmp_path / "unused.mp4").exists()


def test_cli_camera_index_and_task_kwargs(tmp_path, capsys):
    gif = tmp_path / "front.gif"
    assert _cli("--camera", "2", "--seconds", "0.5", "--fps", "4", "--width", str(W), "--height", str(H),
                "--noshadows", "--noprogress", "--task", "treadmill_trot_energy", "--task_kwargs",
                '{"belt_speed": 0.3}', "--output", str(gif)) == 0
    assert "camera laelaps/front" in capsys.readouterr().out


def test_cli_errors_are_one_line_with_status_2(tmp_path):
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.rollout", "--camera", "9", "--output",
                           str(tmp_path / "x.mp4")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0, proc.stderr
    assert proc.stderr.startswith("python -m laelaps_dmc.rollout: error: unknown camera 9")
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.rollout", "--help"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and "--strip_count" in proc.stdout


def test_missing_policy_file(tmp_path, capsys):
    missing = tmp_path / "no_such_policy.pt"
    with pytest.raises(FileNotFoundError, match="no_such_policy.pt.*does not exist"):
        policy_lib.make_policy(str(missing), _env())
    with pytest.raises(FileNotFoundError, match="does not exist"):
        _cli("--policy", str(missing), "--output", str(tmp_path / "x.mp4"))
    assert not (tmp_path / "x.mp4").exists()


def _corrupt(tmp_path):
    path = tmp_path / "corrupt_policy.pt"
    path.write_bytes(b"this is not a policy \x00\x01\x02")
    return str(path)


def test_corrupt_policy_file_error_names_the_file(tmp_path):
    with pytest.raises(ValueError, match="corrupt_policy.pt"):
        policy_lib.make_policy(_corrupt(tmp_path), _env())


def test_policy_directory_is_refused_with_a_hint(tmp_path):
    with pytest.raises(FileNotFoundError, match="is a directory"):
        policy_lib.make_policy(str(tmp_path), _env())


def test_trained_policy_is_used(tmp_path):
    """A policy.pt whose last layer outputs a fixed loc drives the rollout with that action."""
    import torch
    env = _env()
    spec = env.action_spec()
    mlp = torch.nn.Sequential(torch.nn.Linear(90, 8), torch.nn.ReLU(), torch.nn.Linear(8, 24))
    with torch.no_grad():
        mlp[2].weight.zero_()
        mlp[2].bias.zero_()  # loc = 0: the middle of the bounds
    data = policy_lib.policy_data(task_name="trot", obs_dim=90, action_dim=12, observation_keys=[],
                                  action_low=spec.minimum, action_high=spec.maximum, actor_mlp=mlp,
                                  hidden_sizes=[8], activation="relu", config={}, step=0)
    path = tmp_path / "policy.pt"
    torch.save(data, path)
    result = rollout.rollout(env, policy_lib.make_policy(str(path), env), seconds=1.0)
    np.testing.assert_allclose(result.actions, np.tile((spec.minimum + spec.maximum) / 2, (2, 1)))


def test_bad_output_names(tmp_path):
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        rollout.VideoWriter(tmp_path / "x.avi", fps=30)
    with pytest.raises(cli.FlagError, match="--frames=.*strip.jpg.*ending in .png"):
        _cli("--frames", str(tmp_path / "strip.jpg"))


def test_a_frame_larger_than_the_offscreen_framebuffer_is_a_one_line_error(tmp_path):
    """--width 100000 ended in mujoco.FatalError "Offscreen framebuffer is not complete" after the video file was
    opened; now it is refused first, with the limit."""
    import subprocess
    import sys
    width, height = rollout.max_frame_size()
    out = tmp_path / "x.mp4"
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.rollout", "--width", "100000", "--seconds", "0.5",
                           "--noprogress", "--output", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0, proc.stderr
    assert proc.stderr.startswith("python -m laelaps_dmc.rollout: error: --width=100000 is not allowed; expected "
                                  f"at most {width} x {height} px")
    assert "offscreen buffer, 640 x 480 px" in proc.stderr and not out.exists()
    with pytest.raises(cli.FlagError, match=f"--height={height + 1} is not allowed; expected at most {width} x"):
        _cli("--height", str(height + 1), "--output", str(out))
    env = _env()
    with pytest.raises(ValueError, match=f"frame size {width + 1} x 48 px is too large; expected at most {width}"):
        rollout.render_episode(env, policy_lib.nominal_policy(env), seconds=0.5, width=width + 1, height=48)
    # Above the model's 640 x 480 buffer and within the limit still renders: the buffer grows.
    r = rollout.render_episode(env, policy_lib.nominal_policy(env), seconds=0.5, fps=2, width=700, height=24,
                               shadows=False)
    assert r.frames.shape == (1, 24, 700, 3)


def test_missing_output_directories_are_created(tmp_path):
    video, strip = tmp_path / "v" / "w" / "a.gif", tmp_path / "s" / "strip.png"
    assert _cli("--seconds", "0.5", "--fps", "2", "--width", str(W), "--height", str(H), "--noshadows",
                "--noprogress", "--output", str(video), "--frames", str(strip), "--strip_count", "1") == 0
    assert iio.imread(video, index=None).shape == (1, H, W, 3)  # a one-frame GIF too (pillow wants a number)
    assert iio.imread(strip).shape == (H, W, 3)
    (tmp_path / "a_file").write_text("")
    with pytest.raises(cli.FlagError, match="--frames=.*cannot create its directory"):
        _cli("--seconds", "0.5", "--width", str(W), "--height", str(H), "--frames", str(tmp_path / "a_file" / "s.png"))
