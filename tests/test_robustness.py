"""The robustness benchmark's conditions (lateral pushes, a belt whose speed changes) and `evaluate --suite
robustness`: the physics of each disturbance, its reproducibility from a seed, and the report."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from laelaps_dmc import robustness, suite
from laelaps_dmc.env import pushes


def _episode(task, **kwargs):
    """One nominal-gait episode: the lateral force on the trunk at every 2 ms control tick, the belt speed at every
    agent step, and the environment."""
    env = suite.load("laelaps", task, task_kwargs={"random": 7, **kwargs})
    env.reset()
    trunk_force = env.physics.bind(env.task.robot.trunk).xfrc_applied
    forces, belt = [], []
    tick = env.task.control_tick

    def recording_tick(physics):
        tick(physics)
        forces.append(float(trunk_force[1]))

    env.task.control_tick = recording_tick
    ts = None
    while ts is None or not ts.last():
        ts = env.step(env.task.nominal_action)
        if hasattr(env.task.arena, "current_belt_speed"):
            belt.append(env.task.arena.current_belt_speed)
    return env, np.array(forces), belt


def test_a_push_schedule_delivers_its_impulse_and_repeats_from_its_seed():
    draw = lambda seed: pushes.PushSchedule.draw(np.random.RandomState(seed), 10.0, (2.0, 4.0), 0.1, 30.0)  # noqa
    a, b, c = draw(3), draw(3), draw(4)
    np.testing.assert_array_equal(a.start, b.start)
    assert not np.array_equal(a.start, c.start)
    gaps = np.diff(np.concatenate([[-0.1], a.start])) - 0.1  # the gap before each push, after the previous one
    assert len(a.start) >= 6 and np.all(gaps >= 2.0 - 1e-9) and np.all(gaps <= 4.0 + 1e-9)
    # The force integrates to the impulse over each push (2 ms ticks) and is zero between pushes.
    t = np.arange(0.0, 30.0, 0.002) + 0.001
    force = np.array([a.force_at(x) for x in t])
    for start, f in zip(a.start, a.force):
        window = (t >= start) & (t < start + 0.1)
        assert np.sum(force[window]) * 0.002 == pytest.approx(10.0 * np.sign(f), rel=0.03)
    assert np.count_nonzero(force) == pytest.approx(len(a.start) * 50, abs=len(a.start))


def test_pushes_move_the_trunk_sideways_and_leave_the_start_of_the_seed_alone():
    calm, calm_forces, _ = _episode("trot_energy")
    pushed, forces, _ = _episode("trot_energy", push=20.0)
    assert not np.any(calm_forces)
    # Each push acts for 50 ticks of 2 ms at 200 N: 20 N s along +y or -y.
    assert np.max(np.abs(forces)) == pytest.approx(20.0 / 0.1)
    elapsed = len(forces) * 0.002  # the episode may end (at the goal) before the schedule's last pushes
    whole = np.count_nonzero(pushed.task._pushes.start + 0.1 <= elapsed)
    assert whole >= 2
    assert np.sum(np.abs(forces)) * 0.002 == pytest.approx(20.0 * whole, rel=0.03)
    # The same seed: the same initial yaw (the schedule is the episode's last draw), then another trajectory.
    assert calm.task._pushes is None and len(pushed.task._pushes.start) >= 1
    calm_env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 7})
    pushed_env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 7, "push": 20.0})
    calm_env.reset()
    pushed_env.reset()
    np.testing.assert_array_equal(calm_env.physics.data.qpos, pushed_env.physics.data.qpos)
    assert calm.task.metrics["lateral_position"] != pushed.task.metrics["lateral_position"]


def test_bad_push_settings_name_the_value():
    for kwargs, text in (({"push": -1.0}, "push=-1.0"), ({"push": 1e3}, "push=1000.0"),
                         ({"push_interval": (3.0, 1.0)}, "push_interval"), ({"push_duration": 0.0}, "push_duration")):
        with pytest.raises(ValueError, match=text):
            suite.load("laelaps", "trot_energy", task_kwargs=kwargs)


def test_the_belt_speed_changes_every_interval_within_its_range_and_repeats_from_the_seed():
    kwargs = {"belt_speed": 0.25, "belt_speed_change": 0.1, "belt_speed_interval": 2.0, "time_limit": 12.0,
              "goal_distance": 100.0}
    _, _, belt = _episode("treadmill_trot_energy", **kwargs)
    _, _, again = _episode("treadmill_trot_energy", **kwargs)
    assert belt == again
    speeds = np.array(belt)
    assert np.all((speeds >= 0.15 - 1e-12) & (speeds <= 0.35 + 1e-12))
    # Agent steps are 0.5 s: a new speed at the start of every 4th step (t = 2, 4, 6 s), held in between.
    changes = np.flatnonzero(np.diff(speeds)) + 1
    assert len(changes) >= 3 and np.all(changes % 4 == 0)
    _, _, steady = _episode("treadmill_trot_energy", belt_speed=0.25, time_limit=5.0, goal_distance=100.0)
    assert set(steady) == {0.25}
    with pytest.raises(ValueError, match="belt_speed_change"):
        suite.load("laelaps", "treadmill_trot_energy", task_kwargs={"belt_speed": 1.9, "belt_speed_change": 0.5})


def test_the_suite_reports_every_condition_and_its_worst(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONWARNINGS="ignore::DeprecationWarning")
    out = tmp_path / "rob"
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.evaluate", "--suite", "robustness", "--policy",
                           "nominal,random", "--episodes", "1", "--conditions", "flat,push_10Ns", "--noprogress",
                           "--output_dir", str(out)], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.load(open(out / "robustness.json"), parse_constant=lambda name: pytest.fail(f"{name} in JSON"))
    assert [r["label"] for r in report] == ["nominal", "random"]
    for r in report:
        assert list(r["conditions"]) == ["flat", "push_10Ns"]
        assert r["conditions"]["push_10Ns"]["task_kwargs"] == {"push": robustness.PUSH}
        assert all("trace" not in e for c in r["conditions"].values() for e in c["episodes"])
        goals = {n: c["summary"]["success"]["mean"] for n, c in r["conditions"].items()}
        assert r["summary"]["worst_success"] == min(goals.values())
    # The nominal gait reaches the flat goal; a uniformly random actor does not.
    assert report[0]["conditions"]["flat"]["summary"]["success"]["mean"] == 1.0
    assert report[1]["summary"]["worst_success"] == 0.0
    text = open(out / "robustness.md").read()
    assert "| nominal |" in text and "worst condition" in text and "--suite=robustness" in text


def test_an_unknown_condition_is_a_one_line_error():
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONWARNINGS="ignore::DeprecationWarning")
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.evaluate", "--suite", "robustness", "--conditions",
                           "flat,moon"], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 2 and "moon" in proc.stderr and "push_10Ns" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_imu_noise_stays_within_its_scales_leaves_the_physics_alone_and_repeats_from_the_seed():
    from laelaps_dmc.env.config import IMU_NOISE

    def observe(**kwargs):
        env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 2, **kwargs})
        steps = [env.reset()]
        for _ in range(3):
            steps.append(env.step(env.task.nominal_action))
        return [ts.observation for ts in steps], env.physics.data.qpos.copy()

    clean, qpos = observe()
    noisy, noisy_qpos = observe(imu_noise=1.0)
    again, _ = observe(imu_noise=1.0)
    np.testing.assert_array_equal(qpos, noisy_qpos)  # the noise is in what the robot senses, not in what it does
    for name, half in IMU_NOISE.items():
        key = f"laelaps/{name}"
        diff = np.concatenate([np.ravel(n[key] - c[key]) for n, c in zip(noisy, clean)])
        assert np.max(np.abs(diff)) <= half and np.std(diff) > 0.3 * half  # uniform on [-h, h]: std h / sqrt(3)
        np.testing.assert_array_equal(np.concatenate([np.ravel(o[key]) for o in noisy]),
                                      np.concatenate([np.ravel(o[key]) for o in again]))
    with pytest.raises(ValueError, match="imu_noise=-1"):
        suite.load("laelaps", "trot_energy", task_kwargs={"imu_noise": -1})
