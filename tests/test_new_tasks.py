"""trot_energy_gains, slope_trot_energy, rough_trot_energy and domain randomisation."""

import mujoco
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils
from torchrl.envs.utils import check_env_specs

from laelaps_dmc.env import arenas, scene
from laelaps_dmc.control import controller, energy
from laelaps_dmc import suite, tune_gait
from laelaps_dmc.learning.torchrl_env import make_env

NEW_TASKS = ("trot_energy_gains", "slope_trot_energy", "rough_trot_energy")
DEFAULT_SLOPE = arenas.Slope().slope
DEFAULT_AMPLITUDE = arenas.RoughFloor().amplitude


def _env(task, seed=0, **task_kwargs):
    env = suite.load("laelaps", task, task_kwargs={"random": seed, **task_kwargs})
    env.reset()
    return env


# --------------------------------------------------------------------------------------------------- conformance


class _Conformance(test_utils.EnvironmentTestMixin):
    """dm_env's own checks: specs, reset / step types, 2 x 20 random actions across episode ends (3 s episodes)."""

    TASK = None

    def make_object_under_test(self):
        return suite.load("laelaps", self.TASK, task_kwargs={"random": 0, "time_limit": 3.0})


class GainsConformanceTest(_Conformance, absltest.TestCase):
    TASK = "trot_energy_gains"


class SlopeConformanceTest(_Conformance, absltest.TestCase):
    TASK = "slope_trot_energy"


class RoughConformanceTest(_Conformance, absltest.TestCase):
    TASK = "rough_trot_energy"


@pytest.mark.parametrize("task", NEW_TASKS)
def test_torchrl_specs(task):
    env = make_env(task, seed=0, task_kwargs={"time_limit": 1.5})
    check_env_specs(env)
    assert env.action_spec.shape == ((16,) if task == "trot_energy_gains" else (12,))
    assert env.observation_spec["observation"].shape == (90,)


def test_new_tasks_are_listed_apart_from_the_papers():
    assert set(suite.EXTRA_TASKS) == {("laelaps", t) for t in ("treadmill_trot_energy", "terrain_trot_energy",
                                                               "trot_cot", "trot_cot_gains", "terrain_trot_cot",
                                                               "treadmill_trot_cot",
                                                               *NEW_TASKS)}
    assert not set(suite.EXTRA_TASKS) & set(suite.BENCHMARKING)
    assert set(suite.EXTRA_TASKS) <= set(suite.ALL_TASKS)
    assert set(NEW_TASKS) <= set(suite.TASKS_BY_DOMAIN["laelaps"])


# ------------------------------------------------------------------------------------------------- leg groups

@pytest.mark.parametrize("task, groups, size", [("trot_energy", "same", 3), ("trot_energy", "diagonal", 6),
                                                 ("trot_energy_gains", "same", 7), ("slope_trot_energy", "same", 3)])
def test_a_grouped_action_walks_as_its_expansion_to_one_triple_per_leg(task, groups, size):
    grouped = suite.load("laelaps", task, task_kwargs={"random": 3, "leg_groups": groups})
    per_leg = suite.load("laelaps", task, task_kwargs={"random": 3})
    spec = grouped.action_spec()
    assert spec.shape == (size,) and spec.name.split("\t")[:3] == [
        {"same": "RF+RH+LF+LH", "diagonal": "RF+LH"}[groups] + f"/{p}" for p in ("x0", "y0", "a")]
    grouped.reset(), per_leg.reset()
    rng = np.random.default_rng(0)
    n = 3 * {"same": 1, "diagonal": 2}[groups]
    for _ in range(3):  # random grouped actions, each expanded by hand: the same physics bit for bit
        action = rng.uniform(spec.minimum, spec.maximum)
        gait = action[:n].reshape(-1, 3)
        legs = {"same": [0, 0, 0, 0], "diagonal": [0, 1, 1, 0]}[groups]  # RF, RH, LF, LH -> group
        expanded = np.concatenate([np.concatenate([gait[g] for g in legs]), action[n:]])
        a, b = grouped.step(action), per_leg.step(expanded)
        np.testing.assert_array_equal(grouped.physics.data.qpos, per_leg.physics.data.qpos)
        assert a.reward == b.reward
        np.testing.assert_array_equal(grouped.task.last_action, per_leg.task.last_action)
    # The nominal action in the grouped layout is the per-leg nominal's (on the slope: shifted with the incline).
    nominal = controller.expand_groups(grouped.task.nominal_action[:n], controller.LEG_GROUPS[groups])
    np.testing.assert_array_equal(nominal, per_leg.task.nominal_action[:12])
    with pytest.raises(ValueError, match=rf"expected \({size},\): RF"):
        grouped.step(np.zeros(12 if size != 12 else 3))


# ------------------------------------------------------------------------------------------- trot_energy_gains


def test_gains_action_is_the_gait_then_hip_and_knee_gains():
    env = _env("trot_energy_gains")
    spec = env.action_spec()
    assert spec.shape == (16,) and spec.name.split("\t")[12:] == ["hip/kp", "hip/kv", "knee/kp", "knee/kv"]
    np.testing.assert_array_equal(spec.minimum[12:], controller.GAIN_LOWER)
    np.testing.assert_array_equal(spec.maximum[12:], controller.GAIN_UPPER)
    assert np.all(controller.GAIN_LOWER[[0, 2]] <= controller.DEFAULT_KP)
    assert np.all(controller.DEFAULT_KP <= controller.GAIN_UPPER[[0, 2]])
    assert np.all(controller.GAIN_LOWER[[1, 3]] <= controller.DEFAULT_KV)
    assert np.all(controller.DEFAULT_KV <= controller.GAIN_UPPER[[1, 3]])
    with pytest.raises(ValueError, match=r"expected \(16,\).*hip/kp, hip/kv, knee/kp, knee/kv"):
        env.step(np.zeros(12))
    with pytest.raises(ValueError, match="knee/kv=nan"):
        env.step(np.r_[env.task.nominal_action[:15], np.nan])


def test_nominal_gains_reproduce_trot_energy():
    gains, plain = _env("trot_energy_gains"), _env("trot_energy")
    for _ in range(2):
        gains.step(gains.task.nominal_action)
        plain.step(plain.task.nominal_action)
    np.testing.assert_array_equal(gains.physics.data.qpos, plain.physics.data.qpos)
    assert gains.task.metrics["energy_total"] == plain.task.metrics["energy_total"]


def test_the_action_gains_drive_the_pv_law_and_the_metrics():
    env = _env("trot_energy_gains")
    m = env.task.metrics
    assert (m["step_kp_hip"], m["step_kv_hip"], m["step_kp_knee"], m["step_kv_knee"]) == (2000, 40, 2000, 60)
    action = env.task.nominal_action
    action[12:] = [900.0, 30.0, 4000.0, 1e4]  # the knee Kv lies above the box: clipped to 180
    env.step(action)
    m = env.task.metrics
    assert (m["step_kp_hip"], m["step_kv_hip"], m["step_kp_knee"], m["step_kv_knee"]) == (900, 30, 4000, 180)
    # The PV torque of the step's last tick, recomputed from the targets and the samples with these gains.
    task = env.task
    tau, qdot = task.last_step_samples
    kp, kv = controller.per_actuator((900, 4000)), controller.per_actuator((30, 180))
    np.testing.assert_array_equal(task.controller.kp, kp)
    np.testing.assert_array_equal(task.controller.kv, kv)
    assert not np.allclose(tau[-1], 0)
    env.reset()  # a new episode starts from the configured gains
    assert env.task.metrics["step_kp_knee"] == 2000 and env.task.controller.kp[1] == 2000


def test_gain_upper_narrows_the_gains_the_action_can_command():
    """A hip Kv cap (e.g. the 45 N m s/rad under which the gait-plus-gains never clips at liftoff) is the action's
    bound: the spec says it, a larger command acts at the cap, and the default edges stay for the other gains."""
    capped = _env("trot_cot_gains", gain_upper=[5000, 45, 5000, 180])
    spec = capped.action_spec()
    np.testing.assert_array_equal(spec.maximum[12:], [5000, 45, 5000, 180])
    np.testing.assert_array_equal(spec.minimum[12:], controller.GAIN_LOWER)
    action = capped.task.nominal_action
    action[12:] = [2000.0, 80.0, 2000.0, 60.0]
    capped.step(action)
    assert capped.task.metrics["step_kv_hip"] == 45.0
    np.testing.assert_array_equal(capped.task.controller.kv, controller.per_actuator((45.0, 60.0)))
    assert capped.task.config.to_kwargs()["gain_upper"] == [5000.0, 45.0, 5000.0, 180.0]
    # The same command without the cap acts as given.
    free = _env("trot_cot_gains")
    free.step(action)
    assert free.task.metrics["step_kv_hip"] == 80.0


def test_swing_gain_upper_bounds_the_swing_set_alone():
    """With phase_gains, swing_gain_upper caps the swing set (e.g. the hips' Kv at 45, under which they never meet
    their limit at liftoff) and leaves the stance set its box: the spec says it and a larger swing command acts at
    the cap."""
    env = _env("trot_cot_gains", phase_gains=True, swing_gain_upper=[5000, 45, 5000, 180])
    spec = env.action_spec()
    np.testing.assert_array_equal(spec.maximum[12:16], controller.GAIN_UPPER)
    np.testing.assert_array_equal(spec.maximum[16:], [5000, 45, 5000, 180])
    action = env.task.nominal_action
    action[12:] = [2000.0, 80.0, 2000.0, 60.0] * 2
    env.step(action)
    np.testing.assert_array_equal(env.task.controller.kv, controller.per_actuator((80.0, 60.0)))
    np.testing.assert_array_equal(env.task.controller.kv_swing, controller.per_actuator((45.0, 60.0)))
    assert env.task.config.to_kwargs()["swing_gain_upper"] == [5000.0, 45.0, 5000.0, 180.0]
    # A tune_gait search over both sets spans each set's own box.
    top = tune_gait.from_unit(np.ones(11), "same", gains=2,
                              gain_upper=np.concatenate([controller.GAIN_UPPER, [5000, 45, 5000, 180]]))
    np.testing.assert_allclose(top[3:], np.concatenate([controller.GAIN_UPPER, [5000, 45, 5000, 180]]))


def test_a_blended_step_change_ramps_the_gains_and_keeps_a_constant_gait_exact():
    # A constant action under action_blend is the unblended trajectory, bit for bit.
    blended, plain = _env("trot_energy_gains", action_blend=0.1), _env("trot_energy_gains")
    for _ in range(2):
        blended.step(blended.task.nominal_action)
        plain.step(plain.task.nominal_action)
    np.testing.assert_array_equal(blended.physics.data.qpos, plain.physics.data.qpos)
    # New gains: the first tick still uses the last step's, the 50th (0.1 s at 500 Hz) and later the new ones;
    # the torques stay within the drives' limits.
    action = blended.task.nominal_action
    action[12:] = [1000.0, 70.0, 800.0, 70.0]
    blended.step(action)
    targets = blended.task._targets
    np.testing.assert_allclose(targets.kp[0], controller.per_actuator((2000.0, 2000.0)))
    np.testing.assert_allclose(targets.kp[50:], np.broadcast_to(controller.per_actuator((1000.0, 800.0)), (200, 8)))
    assert np.all(np.diff(targets.kp[:51, 0]) < 0) and np.all(np.diff(targets.kv[:51, 0]) > 0)
    tau, _ = blended.task.last_step_samples
    assert np.abs(tau).max() > 0 and np.all(np.abs(tau) <= blended.task.controller.torque_limit + 1e-9)


# --------------------------------------------------------------------------------------------------- slope


def test_default_slope_is_one_a_trot_climbs():
    assert 5.0 <= DEFAULT_SLOPE <= 8.0


@pytest.mark.parametrize("slope", [DEFAULT_SLOPE, -DEFAULT_SLOPE])
def test_nominal_gait_walks_3_s_on_the_slope(slope):
    env = _env("slope_trot_energy", slope=slope)
    task = env.task
    theta = np.deg2rad(slope)
    trunk = env.physics.bind(task.robot.trunk)
    # Spawned pitched with the incline, toes just above it.
    toes = env.physics.bind(task.robot.toes)
    clearance = [z - r - task.arena.ground_height(x, y) for (x, y, z), r in zip(toes.xpos, toes.size[:, 0])]
    assert np.all(np.abs(clearance) < 0.01)  # vertical gap of each toe sphere above the incline [m]
    start = trunk.xpos.copy()
    for _ in range(6):
        ts = env.step(task.nominal_action)
        assert not ts.last() and task.metrics["fallen"] == 0.0
    m = task.metrics
    # Progress is along the incline: the trunk's displacement projected onto (cos theta, 0, sin theta).
    along = (trunk.xpos - start) @ np.array([np.cos(theta), 0.0, np.sin(theta)])
    assert m["distance"] == pytest.approx(along, abs=1e-9) and m["distance"] > 0.3
    assert m["height_gain"] == pytest.approx(trunk.xpos[2] - start[2], abs=1e-9)
    assert m["height_gain"] == pytest.approx(m["distance"] * np.sin(theta), abs=0.03)
    weight = task.robot.total_mass(env.physics) * energy.GRAVITY
    assert m["cost_of_transport"] == pytest.approx(m["energy_total"] / (weight * m["distance"]))
    assert m["cost_of_transport_net"] == pytest.approx(
        (m["energy_total"] - weight * m["height_gain"]) / (weight * m["distance"]))
    assert (m["cost_of_transport_net"] < m["cost_of_transport"]) == (slope > 0)


def test_slope_nominal_shifts_the_ellipses_with_the_incline():
    level = _env("trot_energy").task.nominal_action.reshape(4, 3)
    down = _env("slope_trot_energy", slope=-DEFAULT_SLOPE).task.nominal_action.reshape(4, 3)
    shift = scene.home_height() * np.tan(np.deg2rad(DEFAULT_SLOPE))
    np.testing.assert_allclose(down[:, 0], level[:, 0] + shift)
    np.testing.assert_array_equal(down[:, 1:], level[:, 1:])


# --------------------------------------------------------------------------------------------------- rough


def test_nominal_gait_walks_3_s_on_rough_ground():
    env = _env("rough_trot_energy")
    task = env.task
    assert task.arena.amplitude == DEFAULT_AMPLITUDE
    heights = task.arena.heights
    assert np.abs(heights).max() == pytest.approx(DEFAULT_AMPLITUDE)
    trunk = env.physics.bind(task.robot.trunk)
    for _ in range(6):
        ts = env.step(task.nominal_action)
        assert not ts.last() and task.metrics["fallen"] == 0.0
    assert task.metrics["distance"] > 0.5  # past the level patch (0.5 m) onto the bumps
    assert trunk.xpos[0] > 0.5 + task.arena._correlation_length  # pylint: disable=protected-access


def _terrain(env):
    return np.array(env.physics.model.hfield_data, copy=True)


def test_two_seeds_give_two_terrains_and_a_seed_repeats_its_terrain():
    a, b, a_again = _env("rough_trot_energy", 1), _env("rough_trot_energy", 2), _env("rough_trot_energy", 1)
    assert not np.allclose(_terrain(a), _terrain(b))
    np.testing.assert_array_equal(_terrain(a), _terrain(a_again))
    first = _terrain(a)
    a.reset()  # every episode draws a new one, without a recompile
    assert not np.allclose(_terrain(a), first)
    assert not a.task.arena.recompile_on_regenerate


def test_the_physics_heightfield_is_the_arenas_ground_height():
    env = _env("rough_trot_energy", 3, amplitude=0.05)
    arena, physics = env.task.arena, env.physics
    rng = np.random.default_rng(0)
    hfield = physics.bind(arena.ground_geoms[0]).element_id
    for x, y in zip(rng.uniform(-0.9, 6.9, 100), rng.uniform(-1.9, 1.9, 100)):
        distance = mujoco.mj_rayHfield(physics.model.ptr, physics.data.ptr, hfield, np.array([x, y, 1.0]),
                                       np.array([0, 0, -1.0]))
        assert 1.0 - distance == pytest.approx(arena.ground_height(x, y), abs=1e-3)
    # The spawn patch is level and the robot stands home_height above it.
    assert arena.ground_height(0.0, 0.0) == 0.0 and arena.ground_height(0.3, -0.2) == 0.0
    assert physics.bind(env.task.robot.trunk).xpos[2] == pytest.approx(scene.home_height(), abs=0.02)


def test_rough_ground_fall_test_reads_the_local_height():
    env = _env("rough_trot_energy")
    task = env.task
    arena = task.arena
    # Raise the terrain under the trunk: the same trunk height is now too low above the local ground.
    x, y, z = env.physics.bind(task.robot.trunk).xpos
    assert not task._judge_failure(env.physics)  # pylint: disable=protected-access
    arena._heights[:] = z - task.config.fall_height / 2  # pylint: disable=protected-access
    assert arena.ground_height(x, y) == pytest.approx(z - task.config.fall_height / 2)
    assert task._judge_failure(env.physics)  # pylint: disable=protected-access


# ------------------------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize("task,kwargs,message", [
    ("slope_trot_energy", {"slope": 90.0}, r"Slope slope=90.0 must be a number in \[-25, 25\]"),
    ("slope_trot_energy", {"slope": "steep"}, r"slope='steep' must be a number"),
    ("rough_trot_energy", {"amplitude": -0.01}, r"amplitude=-0.01 must be a number in \(0, 0.1\]"),
    ("rough_trot_energy", {"amplitude": 0.0}, r"amplitude=0.0 must be a number in \(0, 0.1\]"),
    ("rough_trot_energy", {"correlation_length": 0.01}, r"correlation_length=0.01 must be a number in \[0.08"),
    ("trot_energy", {"slope": 5.0}, r"\['slope'\] do not apply to 'trot_energy'"),
    ("trot_energy", {"randomize_mass": 1.5}, r"randomize_mass=1.5 must be a fraction in \[0, 0.9\]"),
    ("trot_energy", {"randomize_gains": -0.1}, r"randomize_gains=-0.1 must be a fraction"),
    ("trot_energy", {"randomize_masses": 0.1}, r"unknown task arguments \['randomize_masses'\].*randomize_mass"),
    ("trot_energy_gains", {"action_blend": 0.7}, r"action_blend=0.7 must be a duration in \[0, control_timestep"),
    ("trot_energy_gains", {"action_blend": 0.003}, r"action_blend=0.003 s must be a whole multiple of pv_timestep"),
    ("trot_energy", {"leg_groups": "pairs"}, r"leg_groups='pairs' must be one of \['leg', 'diagonal', 'same'\]"),
    ("trot_energy_gains", {"gain_upper": [5000, 45, 5000]}, r"gain_upper=\[5000, 45, 5000\] must be 4 numbers"),
    ("trot_energy_gains", {"gain_upper": [5000, 200, 5000, 180]}, r"gain_upper=.* at most \[5000.0, 120.0"),
    ("trot_energy_gains", {"gain_upper": [5000, 20, 5000, 180]}, r"gain_upper=.* each above \[600.0, 20.0"),
    ("trot_energy_gains", {"gain_upper": "45"}, r"gain_upper='45' must be 4 numbers"),
    ("trot_energy", {"gain_upper": [5000, 45, 5000, 180]}, r"gain_upper=.* this action has no gains"),
    ("trot_energy_gains", {"swing_gain_upper": [5000, 45, 5000, 180]}, r"swing_gain_upper=.* set phase_gains true"),
    ("trot_energy_gains", {"phase_gains": True, "swing_gain_upper": [5000, 200, 5000, 180]},
     r"swing_gain_upper=.* at most \[5000.0, 120.0"),
    ("trot_energy_gains", {"gains_in_action": False}, r"fixes \{'gains_in_action': True\}.*'trot_energy'"),
    ("trot_energy", {"gains_in_action": "yes"}, r"gains_in_action='yes' must be true or false"),
])
def test_bad_arguments_are_refused_with_the_value_and_the_range(task, kwargs, message):
    with pytest.raises(ValueError, match=message):
        suite.load("laelaps", task, task_kwargs=kwargs)


# --------------------------------------------------------------------------------------- domain randomisation

DR = {"randomize_mass": 0.1, "randomize_friction": 0.3, "randomize_torque_constant": 0.1,
      "randomize_resistance": 0.2, "randomize_gains": 0.2}


def test_randomisation_is_off_by_default_and_zero_fractions_change_nothing():
    plain, zeros = _env("trot_energy"), _env("trot_energy", **{k: 0.0 for k in DR})
    assert plain.task.randomization_draw is None
    for _ in range(2):
        plain.step(plain.task.nominal_action)
        zeros.step(zeros.task.nominal_action)
    np.testing.assert_array_equal(plain.physics.data.qpos, zeros.physics.data.qpos)


def test_randomisation_draws_within_the_fractions_seeded_per_episode():
    env = _env("trot_energy", 0, **DR)
    task, physics = env.task, env.physics
    draw = task.randomization_draw
    for factors, fraction in ((draw.mass, 0.1), (draw.torque_constant, 0.1), (draw.resistance, 0.2),
                              (draw.kp, 0.2), (draw.kv, 0.2), (np.array([draw.friction]), 0.3)):
        assert np.all(np.abs(factors - 1) <= fraction)
        assert factors.size == 1 or np.std(factors) > 0  # one factor per body / actuator
    bodies = physics.bind(task.robot.mjcf_model.find_all("body"))
    plain = _env("trot_energy")
    nominal_mass = np.array(plain.physics.bind(plain.task.robot.mjcf_model.find_all("body")).mass)
    np.testing.assert_allclose(bodies.mass, nominal_mass * draw.mass)
    friction = physics.bind(task.arena.ground_geoms).friction[0, 0]
    assert friction == pytest.approx(arenas.GROUND_FRICTION[0] * draw.friction)
    np.testing.assert_allclose(task.controller.kp, controller.per_actuator(controller.DEFAULT_KP) * draw.kp)
    # E_el of eq. (6) uses this robot's K_T and R.
    env.step(task.nominal_action)
    tau, _ = task.last_step_samples
    dt = task.robot.drivetrain
    kt = controller.per_actuator((dt.hip.torque_constant, dt.knee.torque_constant)) * draw.torque_constant
    r = controller.per_actuator((dt.hip.winding_resistance, dt.knee.winding_resistance)) * draw.resistance
    ratio = controller.per_actuator((dt.hip.ratio, dt.knee.ratio))
    assert task.metrics["step_energy_electrical"] == pytest.approx(
        energy.simpson(((tau / ratio / kt) ** 2 * r).sum(axis=1), task.pv_timestep), rel=1e-9)
    # Seeded: the same seed repeats the draw, another seed and the next episode draw anew.
    assert np.array_equal(_env("trot_energy", 0, **DR).task.randomization_draw.mass, draw.mass)
    assert not np.allclose(_env("trot_energy", 1, **DR).task.randomization_draw.mass, draw.mass)
    env.reset()
    assert not np.allclose(task.randomization_draw.mass, draw.mass)


def test_a_renderer_sees_each_episodes_terrain():
    """The in-place update re-uploads the heightfield to an existing GL context."""
    env = _env("rough_trot_energy", 0, amplitude=0.1)
    before = env.physics.render(60, 80, camera_id="top_camera")
    env.reset()  # new terrain while the context exists
    after = env.physics.render(60, 80, camera_id="top_camera")
    fresh = _env("rough_trot_energy", 0, amplitude=0.1)
    fresh.reset()  # the same second terrain, rendered by a context created after it
    np.testing.assert_array_equal(after, fresh.physics.render(60, 80, camera_id="top_camera"))
    assert not np.array_equal(before, after)


@pytest.mark.parametrize("task_kwargs", [{}, {"randomize_mass": 0.1}])
def test_the_cot_reward_sums_to_the_episodes_cost_of_transport(task_kwargs):
    """trot_cot: over an episode the energy channel sums to -w_cot CoT d, with the meter's own CoT and distance (and
    the episode's randomised mass), and the task is trot_energy's physics."""
    kwargs = {"random": 3, "time_limit": 4.0, **task_kwargs}
    env = suite.load("laelaps", "trot_cot", task_kwargs=kwargs)
    twin = suite.load("laelaps", "trot_energy", task_kwargs=kwargs)
    ts, tw = env.reset(), twin.reset()
    energy = 0.0
    while not ts.last():
        ts, tw = env.step(env.task.nominal_action), twin.step(twin.task.nominal_action)
        energy += env.task.metrics["reward_energy"]
    m = env.task.metrics
    assert m["distance"] > 1.0 and m["distance"] == twin.task.metrics["distance"]
    w_cot = env.task.config.weights.w_cot
    assert energy == pytest.approx(-w_cot * m["cost_of_transport"] * m["distance"], rel=1e-9)
