"""The MJX backend against the MuJoCo path: model, controller, energy, rewards, two full agent steps on
every paper task, per-environment resets, the TorchRL env and a short SAC run on its batches.

Cost: one compilation of the batched agent step (batch 4, float64: ~40-60 s on the 2-core VM), shared by every test
through the module's `batch` fixture (same shapes, dtype and static arguments hit JAX's cache); each agent step of
the batch then costs a few seconds (2500 MJX steps).

Tolerances (float64 MJX against C MuJoCo, both converging the Newton solver to the scene's 1e-8): after two agent
steps (5000 physics steps with toe impacts) the measured differences are <= 4e-5 relative on rewards, energies and
metrics and <= 3.4e-4 absolute on the observation (BUILD_NOTES.md, "MJX backend"); the tests allow
RTOL = 5e-4 (relative, floor 1) and OBS_ATOL = 3e-3 (m/s, rad/s, rad), a margin for other CPUs' rounding.
In float32 the MJX physics alone drifts by ~1e-3 in qvel within 500 steps, so float32 cannot be the reference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

jax = pytest.importorskip("jax", reason="the MJX backend needs jax: pip install 'laelaps_dmc[mjx]'")
pytest.importorskip("mujoco.mjx", reason="the MJX backend needs mujoco-mjx: pip install 'laelaps_dmc[mjx]'")

jax.config.update("jax_enable_x64", True)  # the reference precision (see the tolerances above)
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import torch  # noqa: E402

from laelaps_dmc.control import energy as energy_lib  # noqa: E402
from laelaps_dmc.control import kinematics  # noqa: E402
from laelaps_dmc.env import observations, rewards
from laelaps_dmc import suite
from laelaps_dmc.mjx import backend as lmjx  # noqa: E402
from laelaps_dmc.control.controller import ACTION_LOWER, ACTION_UPPER, TrotController, pv_torque  # noqa: E402
from laelaps_dmc.env.robot import quat_to_rpy  # noqa: E402

N = 4
RTOL = 5e-4
OBS_ATOL = 3e-3
TASKS = lmjx.SUPPORTED_TASKS


@pytest.fixture(scope="module")
def batch():
    """Batch of 4, one paper task per environment (the reward variant is data: one compilation for all)."""
    assert len(TASKS) == N and set(TASKS) == {name for _, name in suite.BENCHMARKING}
    return lmjx.BatchedTrot(TASKS, num_envs=N, seed=0, float64=True)


def _strip(name):
    return name.split("/", 1)[1] if "/" in name else name


def _by_name(model, objtype, count):
    return {_strip(mujoco.mj_id2name(model, objtype, i) or ""): i for i in range(count)}


def test_model_is_scene_xml_with_the_suites_drivetrain():
    scene_model = lmjx.build_model()
    env = suite.load("laelaps", "trot_energy")
    a, b = scene_model, env.physics.model.ptr
    assert (a.nq, a.nv, a.nu, a.neq, a.ntendon) == (b.nq, b.nv, b.nu, b.neq, b.ntendon)
    for field in ("timestep", "integrator", "cone", "solver", "iterations", "tolerance", "noslip_iterations",
                  "ls_iterations", "ls_tolerance", "gravity", "jacobian"):
        np.testing.assert_array_equal(getattr(a.opt, field), getattr(b.opt, field), err_msg=field)
    ja, jb = _by_name(a, mujoco.mjtObj.mjOBJ_JOINT, a.njnt), _by_name(b, mujoco.mjtObj.mjOBJ_JOINT, b.njnt)
    for name, i in ja.items():
        if name == "root":
            continue
        j = jb[name]
        assert a.jnt_qposadr[i] == b.jnt_qposadr[j] and a.jnt_dofadr[i] == b.jnt_dofadr[j], name
        for field in ("jnt_range", "jnt_stiffness", "jnt_solref", "jnt_solimp"):
            np.testing.assert_array_equal(getattr(a, field)[i], getattr(b, field)[j], err_msg=f"{field} {name}")
        d, e = a.jnt_dofadr[i], b.jnt_dofadr[j]
        for field in ("dof_armature", "dof_damping", "dof_frictionloss"):
            np.testing.assert_allclose(getattr(a, field)[d], getattr(b, field)[e], rtol=1e-12, err_msg=f"{field} {name}")
    aa, ab = _by_name(a, mujoco.mjtObj.mjOBJ_ACTUATOR, a.nu), _by_name(b, mujoco.mjtObj.mjOBJ_ACTUATOR, b.nu)
    for name, i in aa.items():
        for field in ("actuator_ctrlrange", "actuator_forcerange", "actuator_gear", "actuator_ctrllimited"):
            np.testing.assert_array_equal(getattr(a, field)[i], getattr(b, field)[ab[name]], err_msg=f"{field} {name}")
    ta, tb = _by_name(a, mujoco.mjtObj.mjOBJ_TENDON, a.ntendon), _by_name(b, mujoco.mjtObj.mjOBJ_TENDON, b.ntendon)
    for name, i in ta.items():
        for field in ("tendon_lengthspring", "tendon_stiffness", "tendon_damping"):
            np.testing.assert_allclose(getattr(a, field)[i], getattr(b, field)[tb[name]], rtol=1e-12,
                                       err_msg=f"{field} {name}")
    ba, bb = _by_name(a, mujoco.mjtObj.mjOBJ_BODY, a.nbody), _by_name(b, mujoco.mjtObj.mjOBJ_BODY, b.nbody)
    for name, i in ba.items():
        if name == "world":
            continue
        for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
            np.testing.assert_allclose(getattr(a, field)[i], getattr(b, field)[bb[name]], rtol=1e-12, atol=1e-15,
                                       err_msg=f"{field} {name}")
    # Composer's attachment frame (the free joint's body, at the trunk origin) weighs the arena's compiler
    # boundmass 1e-5 kg (inertia 1e-11): the only extra mass, 2.5e-7 of the robot.
    frame = bb[""]
    assert b.body_mass[frame] == 1e-5 and np.all(b.body_inertia[frame] <= 1e-11)
    assert math.isclose(a.body_mass.sum() + 1e-5, b.body_mass.sum(), rel_tol=1e-12)
    for field in ("eq_data", "eq_solref", "eq_solimp", "eq_type"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-12, err_msg=field)
    ga, gb = _by_name(a, mujoco.mjtObj.mjOBJ_GEOM, a.ngeom), _by_name(b, mujoco.mjtObj.mjOBJ_GEOM, b.ngeom)
    gb["floor"] = gb["ground"]
    for name, i in ga.items():
        for field in ("geom_friction", "geom_solref", "geom_solimp", "geom_contype", "geom_conaffinity",
                      "geom_condim", "geom_margin", "geom_type"):
            np.testing.assert_array_equal(getattr(a, field)[i], getattr(b, field)[gb[name]], err_msg=f"{field} {name}")


def test_controller_targets_and_torques_equal_the_numpy_controller():
    rng = np.random.default_rng(0)
    params, static, config = lmjx.task_params("trot_energy", dtype=jnp.float64)
    controller = TrotController(config.gait, config.kp, config.kv, np.asarray(params.torque_limit),
                                config.pv_timestep, config.ticks_per_step)
    plan = jax.jit(lambda tick, action: lmjx.plan(params, tick, action, static.ticks_per_step))
    for _ in range(6):
        # Wider than the bounds too, so that the workspace projection and its velocity correction run.
        action = rng.uniform(ACTION_LOWER - 0.1, ACTION_UPPER + 0.1)
        tick = int(rng.integers(0, 10_000))
        want = controller.plan(tick, action)
        q_des, qdot_des, clipped = plan(tick, jnp.asarray(action))
        np.testing.assert_allclose(q_des, want.q_des, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qdot_des, want.qdot_des, rtol=1e-9, atol=1e-9)
        assert int(clipped) == want.ik_clipped
        q, qdot = rng.normal(size=(2, 8)) * [[0.5], [5.0]]
        k = int(rng.integers(0, 250))
        torque = lmjx.pv_torque(q_des[k], qdot_des[k], q, qdot, params.kp, params.kv, params.torque_limit)
        np.testing.assert_allclose(torque, controller.torque(want, k, q, qdot), rtol=1e-12, atol=1e-9)
    # Saturation at the drivetrain limits.
    big = pv_torque(np.ones(8), 0.0, np.zeros(8), 0.0, controller.kp, controller.kv, controller.torque_limit)
    np.testing.assert_array_equal(lmjx.pv_torque(jnp.ones(8), 0.0, jnp.zeros(8), 0.0, params.kp, params.kv,
                                                 params.torque_limit), big)
    x, y = rng.uniform(-0.7, 0.7, size=(2, 50))
    for got, want in zip(lmjx.inverse_kinematics(jnp.asarray(x), jnp.asarray(y)), kinematics.inverse(x, y)):
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_energy_and_every_reward_variant_equal_the_numpy_ones():
    rng = np.random.default_rng(1)
    params, static, config = lmjx.task_params("trot_energy", dtype=jnp.float64)
    meter = energy_lib.EnergyMeter(config.ticks_per_step, config.pv_timestep, np.asarray(params.ratio),
                                   np.asarray(params.torque_constant), np.asarray(params.resistance))
    tau, qdot = rng.normal(size=(2, config.ticks_per_step + 1, 8)) * [[[50.0]], [[3.0]]]
    for k in range(config.ticks_per_step):
        meter.record(k, tau[k], qdot[k])
    tau[-1] = tau[-2]  # the meter's zero-order hold
    want = meter.finish_step(qdot[-1])
    got = lmjx.step_energies(jnp.asarray(tau), jnp.asarray(qdot), params.pv_timestep, params.ratio,
                             params.torque_constant, params.resistance)
    np.testing.assert_allclose(got, (want.mechanical, want.electrical, want.joint_accel_integral), rtol=1e-12)
    assert set(lmjx.JAX_REWARDS) == set(rewards.REWARDS), "every registry variant needs a JAX twin"
    weights, fall_weights = rewards.RewardWeights(), rewards.RewardWeights(w_fall=50.0, w_torque_limit=10.0,
                                                                             w_action_rate=3.0)
    reward_by_index = jax.jit(lmjx.reward_by_index)  # one compilation for every variant: the index is data
    for _ in range(20):
        record = rewards.StepRecord(e_act=rng.uniform(0, 200), e_el=rng.uniform(0, 100),
                                    joint_accel_integral=rng.uniform(0, 3e4), dx=rng.normal(0, 0.2),
                                    abs_y_prev=abs(rng.normal(0, 0.1)), abs_y_now=abs(rng.normal(0, 0.1)),
                                    dx_ep=rng.normal(0.5, 1.0), failed=bool(rng.integers(0, 2)),
                                    weight=rng.uniform(300, 500), torque_excess_integral=rng.uniform(0, 0.1),
                                    action_change_sq=rng.uniform(0, 2))
        jax_record = lmjx.Record(**{k: jnp.asarray(getattr(record, k)) for k in lmjx.Record._fields})
        for index, name in enumerate(lmjx.JAX_REWARD_NAMES):
            priced = {**params.weights, "w_fall": jnp.asarray(50.0), "w_torque_limit": jnp.asarray(10.0),
                      "w_action_rate": jnp.asarray(3.0)}
            for w, jax_w in ((weights, params.weights), (fall_weights, priced)):
                reward, channels = rewards.get(name)(record, w)
                got_reward, got_channels = reward_by_index(jnp.asarray(index), jax_record, jax_w)
                assert float(got_reward) == pytest.approx(reward, rel=1e-12, abs=1e-12), name
                for channel, value in channels.items():
                    assert float(got_channels[channel]) == pytest.approx(value, rel=1e-12, abs=1e-12), (name, channel)


def test_imu_from_the_free_joint_equals_the_mujoco_sensors():
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 5})
    env.reset()
    env.step(np.random.default_rng(2).uniform(ACTION_LOWER, ACTION_UPPER))
    data = env.physics.data
    layout = lmjx.model_layout(lmjx.build_model())
    got = np.asarray(lmjx.imu(jnp.asarray(data.qpos), jnp.asarray(data.qvel), layout))
    np.testing.assert_allclose(got[:6], data.sensordata[:6], atol=1e-12)
    np.testing.assert_allclose(got[6:], quat_to_rpy(data.sensordata[9:13]), atol=1e-12)


def _composer_envs():
    envs = [suite.load("laelaps", task, task_kwargs={"random": i}) for i, task in enumerate(TASKS)]
    steps = [env.reset() for env in envs]
    return envs, steps


def test_two_agent_steps_match_mujoco_on_every_paper_task(batch):
    envs, first = _composer_envs()
    qpos0 = np.array([env.physics.data.qpos for env in envs])
    yaw = 2 * np.arctan2(qpos0[:, 6], qpos0[:, 3])
    obs, metrics = batch.reset_to(yaw)
    np.testing.assert_allclose(np.asarray(batch.state.data.qpos), qpos0, atol=1e-15)
    np.testing.assert_allclose(obs, [observations.flatten_observation(ts.observation) for ts in first], atol=1e-12)
    for i, env in enumerate(envs):
        for key in env.task.metric_keys:
            assert float(metrics[key][i]) == pytest.approx(env.task.metrics[key], abs=1e-12), key
    rng = np.random.default_rng(0)
    actions = [np.tile(envs[0].task.nominal_action, (N, 1)), rng.uniform(ACTION_LOWER, ACTION_UPPER, (N, 12))]
    worst = {"reward": 0.0, "energy": 0.0, "metric": 0.0, "obs": 0.0}
    for action in actions:
        out = batch.step(action)
        for i, env in enumerate(envs):
            ts = env.step(action[i])
            task_metrics = env.task.metrics
            rel = lambda got, want: abs(got - want) / max(1.0, abs(want))
            worst["reward"] = max(worst["reward"], rel(float(out["reward"][i]), ts.reward))
            for key in ("step_energy_total", "step_energy_mechanical", "step_energy_electrical",
                        "step_joint_accel_integral"):
                worst["energy"] = max(worst["energy"], rel(float(out["metrics"][key][i]), task_metrics[key]))
            for key in env.task.metric_keys:
                worst["metric"] = max(worst["metric"], rel(float(out["metrics"][key][i]), task_metrics[key]))
            # The torque beyond 0.9 of the limits (the torque-limit cost's integral), from the composer's samples.
            tau = env.task.last_step_samples[0][:-1]
            excess = np.maximum(np.abs(tau) - 0.9 * env.task.controller.torque_limit, 0.0).sum() * env.task.pv_timestep
            worst["energy"] = max(worst["energy"], rel(float(out["record"].torque_excess_integral[i]), excess))
            assert bool(out["terminated"][i]) == (ts.discount == 0.0)
            assert bool(out["terminated"][i] | out["truncated"][i]) == ts.last()
            worst["obs"] = max(worst["obs"], float(np.abs(np.asarray(out["observation"][i])
                                                          - observations.flatten_observation(ts.observation)).max()))
    print("worst differences over 2 agent steps x 4 tasks:", worst)
    assert worst["reward"] < RTOL and worst["energy"] < RTOL and worst["metric"] < RTOL, worst
    assert worst["obs"] < OBS_ATOL, worst


def test_a_batch_of_four_stays_independent(batch):
    batch.seed(7)
    keys = np.asarray(batch.state.key)
    assert len({tuple(k) for k in keys}) == N, "each environment has its own random key"
    yaws = np.asarray([lmjx.quat_to_rpy(q[3:7])[2] for q in batch.state.data.qpos])
    assert len(set(np.round(yaws, 12))) == N and np.all(np.abs(yaws) <= 0.02)
    rng = np.random.default_rng(3)
    action = rng.uniform(ACTION_LOWER, ACTION_UPPER, (N, 12))
    before = batch.state
    out = batch.step(action)
    after = batch.state
    # Another action for environment 3 only, from the same state: the others' results are bit-identical.
    other = action.copy()
    other[3] = ACTION_LOWER
    _, out_other = lmjx._batched_step(batch.model, batch.params, batch.static, before, jnp.asarray(other))
    np.testing.assert_array_equal(np.asarray(out_other["observation"][:3]), np.asarray(out["observation"][:3]))
    assert not np.array_equal(np.asarray(out_other["observation"][3]), np.asarray(out["observation"][3]))
    # Reset environment 2 only: the others keep physics, counters, history and keys.
    batch.reset(np.array([False, False, True, False]))
    reset = batch.state
    for leaf_after, leaf_reset in zip(jax.tree.leaves(after), jax.tree.leaves(reset)):
        leaf_after, leaf_reset = np.asarray(leaf_after), np.asarray(leaf_reset)
        if leaf_after.ndim and leaf_after.shape[0] == N:
            np.testing.assert_array_equal(leaf_reset[[0, 1, 3]], leaf_after[[0, 1, 3]])
    assert int(reset.steps[2]) == 0 and int(reset.tick_count[2]) == 0 and int(after.steps[2]) == 1
    np.testing.assert_allclose(np.asarray(reset.data.qpos[2, 7:]), np.asarray(batch.params.home_qpos[7:]), atol=0)
    assert not np.array_equal(np.asarray(reset.key[2]), np.asarray(after.key[2]))


def test_torchrl_env_is_a_drop_in_with_per_environment_resets():
    from laelaps_dmc.env import metrics as metrics_lib
    from laelaps_dmc.mjx import torchrl_env as mjx_torchrl
    from laelaps_dmc.learning.torchrl_env import make_env
    env = mjx_torchrl.make_mjx_env("trot_energy", N, seed=0, float64=True)
    reference = make_env("trot_energy", 0)
    assert env.batch_size == torch.Size([N])
    assert env.observation_spec["observation"].shape == (N, 90)
    assert env.observation_spec["observation"].dtype == torch.float32
    assert env.action_spec.shape == (N, 12) and float(env.action_spec.space.low.min()) == -1.0
    assert set(env.observation_spec["metrics"].keys()) == set(reference.observation_spec["metrics"].keys())
    assert set(metrics_lib.TASK_METRIC_KEYS) <= set(env.observation_spec["metrics"].keys())
    td = env.reset()
    td["action"] = torch.zeros(N, 12)
    td = env.step(td)
    for key in ("observation", "reward", "done", "terminated", "truncated", "step_count", "episode_reward"):
        assert key in td["next"].keys(), key
    assert env.full_observation_spec.is_in(td["next"].select(*env.full_observation_spec.keys(True, True)))
    # The zero action is the box's middle [m], as ActionScaling maps it.
    base = env.base_env
    np.testing.assert_allclose(base.physical_action(torch.zeros(1, 12))[0], (ACTION_LOWER + ACTION_UPPER) / 2)
    # A "_reset" mask resets those environments only.
    nxt = env.step_mdp(td)
    nxt["_reset"] = torch.tensor([[False], [True], [False], [False]])
    out = env.reset(nxt)
    assert out["step_count"].squeeze(-1).tolist() == [1, 0, 1, 1]
    np.testing.assert_array_equal(out["observation"][[0, 2, 3]].numpy(), td["next", "observation"][[0, 2, 3]].numpy())
    assert np.asarray(base.trot.state.steps).tolist() == [1, 0, 1, 1]


def test_collector_and_sac_learner_write_a_usable_policy(tmp_path):
    from laelaps_dmc.learning import checkpoints, learners, policy as policy_lib, torchrl_env
    from laelaps_dmc.learning.agent import REPLAY_KEYS, make_replay_buffer
    from laelaps_dmc.config import LearnerConfig
    from laelaps_dmc.mjx.torchrl_env import make_mjx_collector
    eval_env = torchrl_env.make_env("trot_energy", 10_000)
    config = LearnerConfig(batch_size=4, buffer_size=64, hidden_sizes=(16, 16), learning_starts=0)
    learner = learners.make_learner(config, eval_env)
    collector = make_mjx_collector("trot_energy", learner.policy, num_envs=N, frames_per_batch=2 * N,
                                   init_random_frames=2 * N, seed=1, float64=True)
    replay = make_replay_buffer(64, 4)
    frames = 0
    for batch in collector:
        assert batch.batch_size == torch.Size([N, 2])
        replay.extend(batch.reshape(-1).select(*REPLAY_KEYS))
        frames += batch.numel()
        for _ in range(4):
            losses = learner.update(replay.sample())
        assert all(torch.isfinite(v) for v in losses.values())
        collector.update_policy_weights_()
        if frames >= 2 * N:
            break
    collector.shutdown()
    low, high = torchrl_env.physical_action_bounds(eval_env)
    data = policy_lib.policy_data(
        task_name="trot_energy", obs_dim=90, action_dim=12,
        observation_keys=list(torchrl_env.observation_keys(eval_env.base_env.composer_env)), action_low=low.tolist(),
        action_high=high.tolist(), actor_mlp=learner.actor_mlp(), hidden_sizes=config.hidden_sizes,
        activation=config.activation, config={"backend": "mjx"}, step=frames)
    path = tmp_path / "policy.pt"
    checkpoints.save_checkpoint(str(path), data)
    policy = policy_lib.load_policy(path)
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0})
    ts = env.reset()
    action = policy(observations.flatten_observation(ts.observation))
    assert np.all(np.asarray(action) >= low - 1e-9) and np.all(np.asarray(action) <= high + 1e-9)
    assert np.isfinite(env.step(action).reward)


def test_train_with_the_mjx_backend(tmp_path):
    from laelaps_dmc import config as config_lib, train
    from laelaps_dmc.learning import policy as policy_lib
    fields = {f for f in config_lib.RUN_FIELDS}
    if not {"backend", "num_envs"} <= fields:
        pytest.skip("RunConfig has no backend / num_envs fields yet (the lead wires --backend mjx into train.py)")
    cfg = config_lib.RunConfig(
        task="trot_energy", seed=0, total_steps=2 * N, backend="mjx", num_envs=N, frames_per_batch=N, eval_every=0,
        eval_episodes=1, checkpoint_every=2 * N, progress=False, logdir=str(tmp_path / "run"),
        task_kwargs={"time_limit": 1.0},
        learner=config_lib.LearnerConfig(batch_size=4, buffer_size=64, hidden_sizes=(16, 16), learning_starts=N))
    train.train(cfg)
    policy = policy_lib.load_policy(tmp_path / "run" / "policy.pt")
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0})
    assert np.isfinite(env.step(policy(observations.flatten_observation(env.reset().observation))).reward)


def test_options_only_the_mujoco_backend_runs_are_refused_by_name():
    from laelaps_dmc.mjx import model as mjx_model
    for kwargs, name in (({"push": 10.0}, "push"), ({"imu_noise": 1.0}, "imu_noise"),
                         ({"privileged_state": True}, "privileged_state"),
                         ({"swing_profile": "speed_matched"}, "swing_profile"), ({"leg_groups": "same"}, "leg_groups"),
                         ({"gains_in_action": True}, "gains_in_action"),
                         ({"torque_limit_termination": 0.5}, "torque_limit_termination"),
                         ({"w_action_rate": 1.0}, "w_action_rate"), ({"speed_cap": 0.3}, "speed_cap"),
                         ({"w_limit_hit": 1.0}, "w_limit_hit")):
        with pytest.raises(ValueError, match=f"{name}=.*MuJoCo backend only"):
            mjx_model.task_params("trot_energy", kwargs)
