"""`python -m laelaps_dmc.view`: the policy plumbing headless, and the real window under Xvfb.

The plumbing tests drive `PolicyPlayback` with dm_control's own viewer `Runtime` (the object the window ticks), so
everything up to the GLFW window runs without a display. The Xvfb test opens the real viewer (MUJOCO_GL=glfw) and
skips when `xvfb-run` is not installed (apt-get install xvfb). ~20 s with Xvfb.
"""

import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from dm_control.viewer import runtime

from laelaps_dmc import load_policy, suite, view
from laelaps_dmc.learning import policy as policy_lib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = os.path.join(ROOT, "agents", "trot_energy", "policy.pt")


def _headless(task, policy_spec, seed, steps):
    """The plain loop: reset, then `steps` agent steps of the policy. Returns (env, actions)."""
    env, policy = view.make_env_and_policy(task, policy_spec, seed, {"random": seed})
    timestep, actions = env.reset(), []
    for _ in range(steps):
        actions.append(policy(timestep.observation))
        timestep = env.step(actions[-1])
    return env, actions


def _run_viewer_runtime(playback, seconds, frame_seconds=0.05):
    """What the window does each frame: Runtime.tick(elapsed wall time, paused=False), until `seconds` are shown;
    then the frames of the agent step under way (a tick may have started one more)."""
    rt = runtime.Runtime(environment=playback)
    ticks = 0
    while playback.physics.data.time < seconds - 1e-9 and ticks < 10_000:  # the shown time, as the window paces it
        rt.tick(frame_seconds, False)
        ticks += 1
    while playback.frames_left:
        playback.step(None)
    return rt


@pytest.mark.parametrize("spec", ["nominal", "random", "shipped"])
def test_viewer_runtime_drives_the_env_like_a_headless_loop(spec):
    spec = SHIPPED if spec == "shipped" else spec
    env, policy = view.make_env_and_policy("trot_energy", spec, 3, {"random": 3})
    calls = []
    playback = view.PolicyPlayback(env, lambda obs: calls.append(policy(obs)) or calls[-1])
    _run_viewer_runtime(playback, 2.0)
    steps = playback.agent_steps
    assert steps in (4, 5) and len(calls) == steps  # the policy acts once per agent step, not per frame
    reference, actions = _headless("trot_energy", spec, 3, steps)
    np.testing.assert_array_equal(np.array(calls), np.array(actions))
    np.testing.assert_array_equal(env.physics.data.qpos, reference.physics.data.qpos)  # the viewer changed nothing
    # The window showed the end of the last agent step.
    np.testing.assert_array_equal(playback.physics.data.qpos, env.physics.data.qpos)
    assert playback.physics.data.time == env.physics.data.time


def test_constant_policy_file(tmp_path):
    if not hasattr(policy_lib, "CONSTANT_PREFIX"):
        pytest.skip("policy.make_policy does not take constant:PATH.json yet")
    env = suite.load("laelaps", "trot")
    action = np.asarray(env.task.nominal_action, float) + 0.002
    path = tmp_path / "gait.json"
    path.write_text(json.dumps({"action": action.tolist()}))
    env, policy = view.make_env_and_policy("trot", f"constant:{path}", 0, {"random": 0})
    calls = []
    playback = view.PolicyPlayback(env, lambda obs: calls.append(policy(obs)) or calls[-1])
    _run_viewer_runtime(playback, 1.0)
    assert len(calls) in (2, 3)
    np.testing.assert_allclose(calls, [action] * len(calls))


def test_playback_frames_advance_at_the_frame_rate():
    env, policy = view.make_env_and_policy("trot", "nominal", 0, {"random": 0})
    playback = view.PolicyPlayback(env, policy, frame_rate=50)
    assert playback.stride == 10  # 500 Hz control ticks / 50 Hz
    playback.reset()
    times = []
    for _ in range(50):  # two agent steps of 25 frames
        timestep = playback.step(None)
        times.append(playback.physics.data.time)
        assert timestep.mid()
    np.testing.assert_allclose(np.diff(times), 0.02, atol=1e-9)
    assert playback.agent_steps == 2 and abs(times[-1] - 1.0) < 1e-9
    coarse = view.PolicyPlayback(view.make_env_and_policy("trot", "nominal", 0, {"random": 0})[0], policy,
                                 frame_rate=2)
    coarse.reset()
    coarse.step(None)
    assert coarse.stride == 250 and coarse.agent_steps == 1 and abs(coarse.physics.data.time - 0.5) < 1e-9


def test_a_push_in_the_window_reaches_the_simulation():
    env, policy = view.make_env_and_policy("trot", "nominal", 0, {"random": 0})
    playback = view.PolicyPlayback(env, policy)
    playback.reset()
    trunk = int(np.argmax(env.physics.model.body_mass))  # the heaviest body: the trunk, on the free joint
    playback.physics.data.xfrc_applied[trunk, 1] = 200.0  # what the viewer's perturbation writes, [N] sideways
    playback.step(None)
    assert not env.physics.data.xfrc_applied.any()  # the push lasted one agent step
    reference, _ = _headless("trot", "nominal", 0, 1)
    lateral = env.physics.data.qpos[1] - reference.physics.data.qpos[1]
    assert lateral > 0.01, lateral  # pushed towards +y


def test_seconds_closes_once_and_stops_the_episode():
    env, policy = view.make_env_and_policy("trot", "nominal", 0, {"random": 0})
    closed = []
    playback = view.PolicyPlayback(env, policy, seconds=1.0, on_done=lambda: closed.append(env.physics.data.time))
    rt = runtime.Runtime(environment=playback)
    for _ in range(100):
        rt.tick(0.2, False)
    assert closed == [pytest.approx(1.0)] and playback.agent_steps == 2
    assert rt.state == runtime.State.STOPPED  # the viewer's episode ended instead of running on
    assert "1.0 s simulated, 2 agent steps, distance" in view.summary(playback)


def _cli(*args, env=None, timeout=180):
    return subprocess.run([sys.executable, "-m", "laelaps_dmc.view", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_command_line_errors_without_a_window():
    headless = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = _cli("--help", env=headless)
    assert proc.returncode == 0 and "--policy" in proc.stdout and "--seconds" in proc.stdout
    proc = _cli("--task", "gallop", env=headless)
    assert proc.returncode == 2 and "--task='gallop'" in proc.stderr and "trot_energy" in proc.stderr
    proc = _cli("--frame_rate", "0", env=headless)
    assert proc.returncode == 2 and "frame_rate" in proc.stderr
    proc = _cli("--task", "trot", env=headless)
    assert proc.returncode == 2 and "no display" in proc.stderr and "xvfb-run" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs Xvfb (apt-get install xvfb) for a real window")
def test_real_window_under_xvfb(tmp_path):
    xvfb = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24"]
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    cmd = [sys.executable, "-m", "laelaps_dmc.view", "--task", "trot_energy", "--policy", SHIPPED, "--seconds", "1.5",
           "--width", "320", "--height", "240", "--seed", "2"]
    proc = subprocess.run(xvfb + cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    match = re.search(r"1\.5 s simulated, 3 agent steps, distance (\S+) m", proc.stdout)
    assert match, proc.stdout[-2000:]
    reference, _ = _headless("trot_energy", SHIPPED, 2, 3)
    assert match.group(1) == f"{reference.task.metrics['distance']:.4g}"
    assert "intercepted an environment error" not in proc.stderr  # the viewer swallows step errors: none happened
    # An error after the restart with GLFW is still one line and exit status 2.
    proc = subprocess.run(xvfb + cmd[:6] + [str(tmp_path / "missing.pt")], capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode == 2 and "missing.pt does not exist" in proc.stderr and "Traceback" not in proc.stderr
