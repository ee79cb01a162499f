"""the trotting tasks through the environment: rates, observations, reward, episodes, suite, viewer."""

import mujoco
import numpy as np
import pytest
from dm_control.viewer import runtime

from laelaps_dmc.control.controller import GAIN_NAMES, GAIN_UPPER, SWING_GAIN_NAMES
from laelaps_dmc.control import energy
from laelaps_dmc import suite
from laelaps_dmc.env.observations import IMU_KEYS, flatten_observation


def _env(task="trot_energy", seed=0, **kwargs):
    env = suite.load("laelaps", task, task_kwargs={"random": seed, **kwargs.pop("task_kwargs", {})}, **kwargs)
    env.reset()
    return env


def test_rates_are_the_papers():
    task = _env().task
    assert task.physics_timestep == pytest.approx(0.0002)
    assert task.pv_timestep == pytest.approx(0.002)
    assert task.control_timestep == pytest.approx(0.5)
    assert task.physics_steps_per_control_step == 2500 and task.ticks_per_control_step == 250
    assert task.substeps_per_tick == 10


def test_observation_spec_is_90_numbers_of_imu_history():
    env = _env()
    spec = env.observation_spec()
    assert list(spec) == sorted(IMU_KEYS) or set(spec) == set(IMU_KEYS)
    assert all(spec[k].shape == (10, 3) for k in IMU_KEYS)
    assert sum(int(np.prod(spec[k].shape)) for k in spec) == 90
    assert flatten_observation(env.reset().observation).shape == (90,)
    with_progress = _env(task_kwargs={"step_progress": True})
    assert "step_progress" in with_progress.observation_spec()
    assert flatten_observation(with_progress.reset().observation).shape == (91,)


def test_last_action_is_observed_as_a_share_of_its_box():
    """With observe_last_action the observation ends with the action just applied, mapped to [-1, 1] of its box
    (clipped as the task clips it), zeros at an episode's start; a grouped or gains action keeps its own size."""
    env = _env(task_kwargs={"observe_last_action": True, "time_limit": 1.5})
    spec = env.action_spec()
    first = env.reset().observation
    np.testing.assert_array_equal(first["last_action"], np.zeros(12))
    assert flatten_observation(first).shape == (102,)
    action = spec.minimum + np.linspace(0.0, 1.0, 12) * (spec.maximum - spec.minimum)
    action[0] = spec.maximum[0] + 1.0  # beyond the box: observed as the clipped action
    ts = env.step(action)
    expected = np.linspace(-1.0, 1.0, 12)
    expected[0] = 1.0
    np.testing.assert_allclose(ts.observation["last_action"], expected, atol=1e-12)
    np.testing.assert_allclose(flatten_observation(ts.observation)[-12:], expected, atol=1e-6)
    np.testing.assert_array_equal(env.reset().observation["last_action"], np.zeros(12))  # a new episode forgets it
    gains = _env("trot_energy_gains", task_kwargs={"observe_last_action": True, "leg_groups": "same"})
    assert gains.observation_spec()["last_action"].shape == gains.action_spec().shape == (7,)


def test_a_new_imu_frame_every_50_ms():
    env = _env()
    sensor = env.task.robot.imu_sensors["velocity"]
    samples = []
    env.add_tick_callback(lambda physics: samples.append(
        (physics.time(), physics.bind(sensor).sensordata.copy())))
    env.step(env.task.nominal_action)
    ts = env.step(env.task.nominal_action)
    frames = ts.observation["laelaps/imu_velocity"]
    times = np.array([t for t, _ in samples])
    values = np.array([v for _, v in samples])
    # The 10 frames of the second step are the samples at 0.55, 0.60, ..., 1.00 s, oldest first.
    for i, t_frame in enumerate(0.55 + 0.05 * np.arange(10)):
        k = int(np.argmin(np.abs(times - t_frame)))
        assert times[k] == pytest.approx(t_frame, abs=1e-9)
        np.testing.assert_allclose(frames[i], values[k], atol=1e-12)
    assert not np.allclose(frames[0], frames[-1])


def test_fast_path_gives_the_per_substep_trajectory():
    fast, slow = _env(), _env(environment_kwargs={"fast_path": False})
    rng = np.random.default_rng(0)
    spec = fast.action_spec()
    for _ in range(3):
        action = rng.uniform(spec.minimum, spec.maximum)
        ts_fast, ts_slow = fast.step(action), slow.step(action)
        np.testing.assert_array_equal(fast.physics.data.qpos, slow.physics.data.qpos)
        np.testing.assert_array_equal(fast.physics.data.qvel, slow.physics.data.qvel)
        for k in IMU_KEYS:
            np.testing.assert_array_equal(ts_fast.observation[k], ts_slow.observation[k])
        assert ts_fast.reward == ts_slow.reward
        assert dict(fast.task.metrics) == pytest.approx(dict(slow.task.metrics), nan_ok=True)


def test_metrics_have_the_same_keys_after_reset_and_after_a_step():
    from laelaps_dmc.env import metrics
    env = _env()
    keys = env.task.metric_keys
    assert keys == metrics.TASK_METRIC_KEYS + ("reward_x", "reward_y", "reward_energy")
    assert tuple(env.task.metrics) == keys
    assert all(metrics.describe(k).unit for k in keys)  # every key is in the schema
    env.step(env.task.nominal_action)
    assert tuple(env.task.metrics) == keys
    with pytest.raises(TypeError):
        env.task.metrics["reward"] = 1.0  # read-only


def test_energy_and_reward_terms_follow_their_equations():
    env = _env(task_kwargs={"init_yaw_noise": 0.0})
    task = env.task
    trunk = task.robot.trunk
    x_start = env.physics.bind(trunk).xpos[0]
    total = 0.0
    for _ in range(4):
        x_prev, y_prev = env.physics.bind(trunk).xpos[:2].copy()
        ts = env.step(task.nominal_action)
        x, y = env.physics.bind(trunk).xpos[:2]
        m = task.metrics
        tau, qdot = task.last_step_samples
        assert tau.shape == qdot.shape == (251, 8)
        ratio = np.array([79.15384615, 98.0] * 4)
        kt = np.array([task.robot.drivetrain.hip.torque_constant, task.robot.drivetrain.knee.torque_constant] * 4)
        res = np.array([task.robot.drivetrain.hip.winding_resistance,
                        task.robot.drivetrain.knee.winding_resistance] * 4)
        p_act = np.abs((tau / ratio) * (qdot * ratio)).sum(axis=1)
        p_el = ((tau / ratio / kt) ** 2 * res).sum(axis=1)
        assert m["step_energy_mechanical"] == pytest.approx(energy.simpson(p_act, 0.002), rel=1e-6)
        assert m["step_energy_electrical"] == pytest.approx(energy.simpson(p_el, 0.002), rel=1e-6)
        assert m["step_energy_total"] == pytest.approx(m["step_energy_mechanical"] + m["step_energy_electrical"])
        total += m["step_energy_total"]
        assert m["energy_total"] == pytest.approx(total)
        dx_ep = x - x_start
        assert m["distance"] == pytest.approx(dx_ep)
        assert m["reward_x"] == pytest.approx(35 * abs(x - x_prev))
        assert m["reward_y"] == pytest.approx(-15 * (abs(y) - abs(y_prev)))
        assert m["reward_energy"] == pytest.approx(-3e-4 * m["step_energy_total"] / (max(dx_ep, 0) + 0.05))
        assert ts.reward == pytest.approx(m["reward_x"] + m["reward_y"] + m["reward_energy"])
        assert m["cost_of_transport"] == pytest.approx(total / (40.0 * 9.81 * dx_ep), rel=1e-3)
    # The torques really were saturated at the drivetrain limits and never beyond.
    assert np.all(np.abs(tau[:, 0::2]) <= 70.21 + 1e-9) and np.all(np.abs(tau[:, 1::2]) <= 109.76 + 1e-9)


@pytest.mark.parametrize("task_name,channel", [("trot", None), ("trot_mech_energy", "reward_energy"),
                                               ("trot_joint_accel", "reward_joint_accel")])
def test_reward_variants(task_name, channel):
    env = _env(task_name)
    ts = env.step(env.task.nominal_action)
    m = env.task.metrics
    if channel is None:
        assert not any(k.startswith("reward_") and k not in ("reward_x", "reward_y") for k in m)
    elif channel == "reward_energy":
        assert m[channel] == pytest.approx(-3e-4 * m["step_energy_mechanical"] / (max(m["distance"], 0) + 0.05))
    else:
        _, qdot = env.task.last_step_samples
        integral = np.sum((np.diff(qdot, axis=0) / 0.002) ** 2) * 0.002
        assert m[channel] == pytest.approx(-2.5e-7 * integral) and integral > 0
    assert ts.reward == pytest.approx(m["reward_x"] + m["reward_y"] + (m[channel] if channel else 0.0))


def test_nominal_action_trots_forward_on_the_floor():
    env = _env("trot_energy")
    for _ in range(20):  # 10 s
        ts = env.step(env.task.nominal_action)
        assert not ts.last()
        assert env.task.metrics["step_ik_clipped"] == 0
    assert env.task.metrics["distance"] >= 1.0
    assert 0.5 < env.task.metrics["cost_of_transport"] < 10


def test_nominal_action_stays_on_the_treadmill():
    env = _env("treadmill_trot_energy")
    for _ in range(20):
        ts = env.step(env.task.nominal_action)
        assert not ts.last()
    assert env.task.arena.on_track(env.physics, env.physics.bind(env.task.robot.trunk).xpos[:2])
    # Progress counts relative to the belt: the belt's travel plus the trunk's displacement.
    belt = env.task.arena.progress_offset(env.physics)
    assert belt == pytest.approx(0.25 * 10, rel=0.02)
    trunk_dx = env.physics.bind(env.task.robot.trunk).xpos[0]
    assert env.task.metrics["distance"] == pytest.approx(belt + trunk_dx, abs=0.01)


def test_bad_and_out_of_range_actions():
    env = _env()
    action = env.task.nominal_action.copy()
    action[4] = np.nan
    with pytest.raises(ValueError, match="RH/y0=nan"):
        env.step(action)
    action[4], action[9] = -0.5, np.inf
    with pytest.raises(ValueError, match="LH/x0=inf"):
        env.step(action)
    with pytest.raises(ValueError, match=r"shape \(11,\)"):
        env.step(np.zeros(11))
    big = env.task.nominal_action.copy()
    big[2], big[1] = 1.0, -2.0
    env.step(big)
    assert env.task.last_action[2] == pytest.approx(0.10) and env.task.last_action[1] == pytest.approx(-0.58)


def test_a_fall_terminates_with_discount_zero_and_time_limit_truncates():
    env = _env("trot", task_kwargs={"fall_height": 0.52})  # the trunk rides ~0.52 m high: soon a "fall"
    spec = env.action_spec()
    low = np.tile([0.0, -0.45, 0.0], 4)  # crouch: the trunk drops below the fall height
    for _ in range(10):
        ts = env.step(np.clip(low, spec.minimum, spec.maximum))
        if ts.last():
            break
    assert ts.last() and ts.discount == 0.0 and env.task.metrics["fallen"] == 1.0
    env = _env("trot", task_kwargs={"time_limit": 1.0})
    steps = 0
    while True:
        ts = env.step(env.task.nominal_action)
        steps += 1
        if ts.last():
            break
    assert steps == 2 and ts.discount == 1.0


def test_goal_ends_the_episode_with_success():
    env = _env("trot", task_kwargs={"goal_distance": 0.2})
    for _ in range(10):
        ts = env.step(env.task.nominal_action)
        if ts.last():
            break
    assert ts.last() and ts.discount == 1.0 and env.task.metrics["success"] == 1.0


def test_seeded_episodes_repeat():
    def trajectory(seed):
        env = _env(seed=seed)
        rng = np.random.default_rng(5)
        spec = env.action_spec()
        for _ in range(2):
            env.step(rng.uniform(spec.minimum, spec.maximum))
        return env.physics.data.qpos.copy()
    np.testing.assert_array_equal(trajectory(3), trajectory(3))
    assert not np.array_equal(trajectory(3), trajectory(4))  # the seed sets the initial heading


def test_suite_names():
    assert ("laelaps", "trot_energy") in suite.ALL_TASKS and len(suite.ALL_TASKS) == 13
    assert set(suite.BENCHMARKING) <= set(suite.ALL_TASKS)
    with pytest.raises(ValueError, match="valid tasks: .*trot_energy"):
        suite.load("laelaps", "gallop")
    with pytest.raises(ValueError, match="valid domains"):
        suite.load("cheetah", "trot_energy")
    with pytest.raises(ValueError, match="unknown task arguments.*no_such_argument.*valid: .*w_en"):
        suite.load("laelaps", "trot", task_kwargs={"no_such_argument": 1})
    with pytest.raises(ValueError, match="multiple of"):
        suite.load("laelaps", "trot", task_kwargs={"control_timestep": 0.4999})


def test_all_tasks_is_every_loadable_task_once_split_into_benchmarking_and_extra():
    """dm_control.suite's convention: ALL_TASKS is every task, BENCHMARKING and EXTRA partition it."""
    names = [task for _, task in suite.ALL_TASKS]
    assert len(names) == len(set(names)) and {domain for domain, _ in suite.ALL_TASKS} == {suite.DOMAIN}
    assert suite.ALL_TASKS == suite.BENCHMARKING + suite.EXTRA_TASKS and suite.EXTRA == suite.EXTRA_TASKS
    assert not set(suite.BENCHMARKING) & set(suite.EXTRA_TASKS)
    assert set(suite.TASKS_BY_DOMAIN) == {suite.DOMAIN} and list(suite.TASKS_BY_DOMAIN[suite.DOMAIN]) == names
    # What `load` accepts: every listed name builds, and the refusal of any other lists exactly these names.
    for name in names:
        assert suite.build_task(name) is not None
    with pytest.raises(ValueError) as error:
        suite.load(suite.DOMAIN, "no_such_task")
    assert str(error.value).endswith(f"valid tasks: {names}")
    assert {"trot", "trot_energy", "treadmill_trot_energy", "rough_trot_energy"} <= set(names)


def test_viewer_runtime_drives_the_environment_without_a_display():
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0})
    rt = runtime.Runtime(environment=env, policy=lambda time_step: env.task.nominal_action)
    times = []
    for _ in range(4):
        rt.tick(time_elapsed=1.0, paused=False)
        times.append(env.physics.data.time)
    assert rt.state == runtime.State.RUNNING
    assert times[-1] > times[1] > 0.4  # one 0.5 s agent step per frame budget
    assert rt._error_logger.errors_found is False  # pylint: disable=protected-access
    mujoco.mj_forward(env.physics.model.ptr, env.physics.data.ptr)  # what the paused viewer does


def test_cost_of_transport_is_never_nan():
    """Before any progress, and when the robot walks backward, the CoT metric reads the documented -1.0."""
    from laelaps_dmc.env.metrics import COT_UNDEFINED
    env = _env("trot", task_kwargs={"dir_leg": 1})  # the planner walks the toes backward
    assert env.task.metrics["cost_of_transport"] == COT_UNDEFINED
    for _ in range(4):
        env.step(env.task.nominal_action)
    assert env.task.metrics["distance"] < 0
    assert env.task.metrics["cost_of_transport"] == COT_UNDEFINED
    assert all(np.isfinite(v) for v in env.task.metrics.values())


@pytest.mark.parametrize("speed,message", [(50.0, r"belt_speed=50.0 must be a number in \[0, 2\]"),
                                           (-0.1, r"belt_speed=-0.1 must be a number in \[0, 2\]"),
                                           ("fast", r"belt_speed='fast' must be a number")])
def test_treadmill_speed_is_bounded_and_validated(speed, message):
    with pytest.raises(ValueError, match=message):
        suite.load("laelaps", "treadmill_trot_energy", task_kwargs={"belt_speed": speed})


def test_fast_belt_wraps_at_every_tick_and_stays_under_the_robot():
    env = _env("treadmill_trot_energy", task_kwargs={"belt_speed": 2.0})
    belt = env.physics.bind(env.task.arena.belt_joint)
    lowest = []
    env.add_tick_callback(lambda physics: lowest.append(float(physics.bind(env.task.arena.belt_joint).qpos[0])))
    env.step(env.task.nominal_action)
    # 1 m of belt each 0.5 s step: without a wrap at every tick it would run 1 m past the wrap point.
    assert min(lowest) > -1.0 - 2.0 * 0.002 - 1e-9 and belt.qpos[0] > -1.0
    assert env.task.arena.progress_offset(env.physics) == pytest.approx(1.0, rel=0.02)


def test_a_failing_step_earns_no_progress_reward():
    """Thrown off a fast treadmill, the robot must not collect the belt's travel as progress."""
    env = _env("treadmill_trot_energy", task_kwargs={"belt_speed": 2.0})
    for _ in range(20):
        ts = env.step(env.task.nominal_action)
        if ts.last():
            break
    m = env.task.metrics
    assert ts.last() and m["fallen"] == 1.0 and ts.discount == 0.0
    assert m["reward_x"] == 0.0 and ts.reward < 5.0


def test_the_torque_limit_cost_is_the_torque_beyond_the_soft_limit_over_the_steps_ticks():
    """Stiff, well-damped PV gains on the standing start drive the motors to their limits."""
    env = _env("trot_energy_gains", task_kwargs={"w_torque_limit": 10.0, "soft_torque_limit": 0.5})
    assert "reward_torque_limit" in env.task.metric_keys
    action = np.concatenate([env.task.nominal_action[:12], GAIN_UPPER])
    paid = []
    for _ in range(3):
        env.step(action)
        tau = env.task.last_step_samples[0][:-1]  # one row per 2 ms tick (the last row is the meter's hold)
        limit = env.task.controller.torque_limit
        want = np.maximum(np.abs(tau) - 0.5 * limit, 0.0).sum() * env.task.pv_timestep
        paid.append(env.task.metrics["reward_torque_limit"])
        assert paid[-1] == pytest.approx(-10.0 * want, rel=1e-12, abs=1e-12)
    assert min(paid) < 0.0  # the start loads some motor beyond half its limit


def test_the_limit_hit_cost_is_paid_once_by_each_step_that_meets_a_torque_limit_after_the_first_gait_cycle():
    """w_limit_hit is paid by a step with any tick at a motor's limit as `torque_limit_share` counts them (none in
    the first gait cycle, where the standing start saturates every gait), the same however many ticks: bounded."""
    env = _env("trot_energy_gains", task_kwargs={"w_limit_hit": 2.0})
    assert "reward_limit_hit" in env.task.metric_keys
    action = np.concatenate([env.task.nominal_action[:12], GAIN_UPPER])
    paid, ticks, before = [], [], 0
    for k in range(1, 9):
        env.step(action)
        paid.append(env.task.metrics["reward_limit_hit"])
        steady = k * env.task.config.ticks_per_step - env.task.config.steady_tick
        total = round(env.task.metrics["torque_limit_share"] * steady) if steady > 0 else 0
        ticks.append(total - before)
        before = total
    assert paid[:2] == [0.0, 0.0]  # the first gait cycle, 1 s: two 0.5 s steps
    assert paid == [-2.0 if n > 0 else 0.0 for n in ticks]
    assert max(ticks) > 1 and min(paid) == -2.0  # the stiffest gains meet a limit on several ticks of a step


def test_with_a_speed_cap_each_step_earns_the_progress_of_the_capped_speed_at_most():
    """The nominal trot covers ~0.1 m per 0.5 s step; a 0.05 m/s cap pays 0.025 m of progress per step, the same
    steps uncapped pay each one's own, and the trot itself (the physics) is the same."""
    capped, plain = _env(task_kwargs={"speed_cap": 0.05}), _env()
    for _ in range(6):
        ts_c = capped.step(capped.task.nominal_action)
        ts_p = plain.step(plain.task.nominal_action)
        assert capped.task.metrics["distance"] == plain.task.metrics["distance"]  # the reward leaves the physics
        want_x = min(plain.task.metrics["reward_x"], 35 * 0.05 * 0.5)
        assert capped.task.metrics["reward_x"] == pytest.approx(want_x)
        assert ts_c.reward == pytest.approx(ts_p.reward - plain.task.metrics["reward_x"] + want_x)
    assert capped.task.metrics["reward_x"] < plain.task.metrics["reward_x"]  # trotting faster than the cap


def test_the_action_rate_cost_is_the_squared_change_of_the_agents_action_as_shares_of_its_box():
    """Nothing on an episode's first step or for a repeated action; the change against the previous step otherwise,
    on the agent's own (grouped) action."""
    env = _env("trot_energy", task_kwargs={"w_action_rate": 4.0, "leg_groups": "same"})
    assert "reward_action_rate" in env.task.metric_keys
    lower, upper, _ = env.task.action_layout
    nominal = env.task.nominal_action
    moved = nominal.copy()
    moved[2] = lower[2] + 0.75 * (upper[2] - lower[2])
    share = (moved[2] - nominal[2]) / (upper[2] - lower[2])
    paid = []
    for action in (nominal, nominal, moved, nominal):
        ts = env.step(action)
        paid.append(env.task.metrics["reward_action_rate"])
        assert ts.reward == pytest.approx(sum(v for k, v in env.task.metrics.items() if k.startswith("reward_")))
    assert paid == pytest.approx([0.0, 0.0, -4.0 * share ** 2, -4.0 * share ** 2], rel=1e-12, abs=1e-12)
    env.reset()
    env.step(moved)  # a new episode's first step: no previous action to change from
    assert env.task.metrics["reward_action_rate"] == 0.0


def test_phase_gains_put_a_swing_set_of_gains_into_the_action_and_equal_sets_change_nothing():
    env = _env("trot_energy_gains", task_kwargs={"phase_gains": True, "leg_groups": "same"})
    lower, upper, names = env.task.action_layout
    assert lower.shape == (3 + 8,) and names[3:] == GAIN_NAMES + SWING_GAIN_NAMES
    np.testing.assert_array_equal(upper[7:], upper[3:7])
    nominal = env.task.nominal_action
    np.testing.assert_array_equal(nominal[7:], nominal[3:7])  # the configured gains in both phases
    plain = _env("trot_energy_gains", task_kwargs={"leg_groups": "same"})
    for _ in range(3):
        ts, ts_plain = env.step(nominal), plain.step(plain.task.nominal_action)
    assert ts.reward == ts_plain.reward
    np.testing.assert_array_equal(env.physics.data.qpos, plain.physics.data.qpos)
    with pytest.raises(ValueError, match="phase_gains=True .*TrotEnergy|phase_gains=True .*action has no gains"):
        _env("trot_energy", task_kwargs={"phase_gains": True})
    with pytest.raises(ValueError, match="phase_gains='yes' must be true or false"):
        _env("trot_energy_gains", task_kwargs={"phase_gains": "yes"})


def test_a_fall_cost_is_paid_on_the_falling_step_only():
    env = _env("treadmill_trot_energy", task_kwargs={"belt_speed": 2.0, "w_fall": 50.0})
    assert "reward_fall" in env.task.metric_keys
    paid = []
    for _ in range(20):
        ts = env.step(env.task.nominal_action)
        m = env.task.metrics
        paid.append(m["reward_fall"])
        assert ts.reward == pytest.approx(sum(v for k, v in m.items() if k.startswith("reward_")))
        if ts.last():
            break
    assert ts.last() and m["fallen"] == 1.0 and paid[-1] == -50.0 and not any(paid[:-1])


def _constant_gains_episode(gait_file, **task_kwargs):
    """The steps and final time step of a tune_gait gait-plus-gains file run as a constant on trot_energy_gains."""
    import json
    import os
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "agents", "tuned_gait_gains",
                        gait_file)
    action = np.array(json.load(open(path))["action"], float)
    env = _env("trot_energy_gains", seed=100, task_kwargs={"time_limit": 3.0, "goal_distance": 100.0, **task_kwargs})
    steps, ts = 0, None
    while ts is None or not ts.last():
        ts = env.step(action)
        steps += 1
    return steps, ts, env.task.metrics


def test_a_step_at_a_torque_limit_ends_the_episode_under_constraints_as_terminations():
    """torque_limit_termination 1: the first step after the first gait cycle in which a motor clips ends the episode
    as terminated (discount 0), not fallen; a gait that never clips runs its whole episode, as with the option off."""
    steps, ts, m = _constant_gains_episode("gait.json", torque_limit_termination=1.0)  # clips at every liftoff
    assert steps == 3 and ts.discount == 0.0 and m["fallen"] == 0.0 and m["torque_limit_share"] > 0
    off = _constant_gains_episode("gait.json")
    assert off[0] == 6 and off[1].discount == 1.0  # the 3 s time limit
    clean = _constant_gains_episode("no_clip_gait_local.json", torque_limit_termination=1.0)
    plain = _constant_gains_episode("no_clip_gait_local.json")
    assert clean[0] == plain[0] == 6 and clean[1].discount == 1.0 and clean[2]["distance"] == plain[2]["distance"]
    with pytest.raises(ValueError, match=r"torque_limit_termination=1.5 must be a probability in \[0, 1\]"):
        _env("trot_energy_gains", task_kwargs={"torque_limit_termination": 1.5})


def test_constraints_as_terminations_act_on_the_training_environments_only():
    from laelaps_dmc import config as config_lib
    from laelaps_dmc.training import build
    cfg = config_lib.RunConfig(task="trot_cot_gains", logdir="/tmp/x", torque_limit_termination=0.5,
                               task_kwargs={"action_blend": 0.1})
    assert build.training_task_kwargs(cfg) == {"action_blend": 0.1, "torque_limit_termination": 0.5}
    assert build.evaluation_task_kwargs(cfg) == {"action_blend": 0.1}
    with pytest.raises(ValueError, match="set the run's torque_limit_termination"):
        config_lib.RunConfig(logdir="/tmp/x", task_kwargs={"torque_limit_termination": 0.5})
    with pytest.raises(ValueError, match=r"torque_limit_termination=2 must be a probability"):
        config_lib.RunConfig(logdir="/tmp/x", torque_limit_termination=2)


def test_constraints_as_terminations_start_at_their_step():
    """--torque_limit_termination_start: the training environments end no episode at a torque limit before that
    agent step and do from it on (a resumed run past it too); the evaluations never."""
    from laelaps_dmc import config as config_lib
    from laelaps_dmc.training import build
    cfg = config_lib.RunConfig(task="trot_cot_gains", logdir="/tmp/x", torque_limit_termination=0.5,
                               torque_limit_termination_start=6000)
    assert "torque_limit_termination" not in build.training_task_kwargs(cfg, step=5999)
    assert build.training_task_kwargs(cfg, step=6000)["torque_limit_termination"] == 0.5
    assert build.training_task_kwargs(cfg, step=9000)["torque_limit_termination"] == 0.5
    assert "torque_limit_termination" not in build.evaluation_task_kwargs(cfg)
    with pytest.raises(ValueError, match=r"torque_limit_termination_start=6000 needs torque_limit_termination > 0"):
        config_lib.RunConfig(logdir="/tmp/x", torque_limit_termination_start=6000)
    with pytest.raises(ValueError, match=r"torque_limit_termination_start=-1 must be an agent step >= 0"):
        config_lib.RunConfig(logdir="/tmp/x", torque_limit_termination=0.5, torque_limit_termination_start=-1)
