"""Gymnasium ids through shimmy: check_env, the flat eq. (11) observation, episode ends, all ids.

Needs the `gymnasium` extra (gymnasium, shimmy); skipped without it. ~10 s.
"""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("shimmy")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import laelaps_dmc  # noqa: E402,F401  (registers the ids)
from laelaps_dmc import gymnasium_envs, load_policy, suite  # noqa: E402
from laelaps_dmc.env.observations import flatten_observation  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_one_id_per_task_registered_on_import():
    tasks = suite.TASKS_BY_DOMAIN["laelaps"]
    assert set(gymnasium_envs.ENV_IDS) == set(tasks)
    assert gymnasium_envs.ENV_IDS["trot_energy"] == "laelaps_dmc/TrotEnergy-v0"
    assert gymnasium_envs.ENV_IDS["treadmill_trot_energy"] == "laelaps_dmc/TreadmillTrotEnergy-v0"
    for task, env_id in gymnasium_envs.ENV_IDS.items():
        assert gymnasium.spec(env_id).kwargs == {"task_name": task}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # importing again must not re-register (gymnasium warns on overrides)
        assert gymnasium_envs.register_envs() == tuple(gymnasium_envs.ENV_IDS.values())


def test_plain_import_registers_the_ids_in_a_fresh_interpreter():
    code = ("import gymnasium, laelaps_dmc; env = gymnasium.make('laelaps_dmc/TrotEnergy-v0'); "
            "print(env.observation_space.shape, env.action_space.shape)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, MUJOCO_GL="egl"))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "(90,) (12,)"


def test_import_works_without_gymnasium():
    code = ("import sys; sys.modules['gymnasium'] = None; import laelaps_dmc; from laelaps_dmc import gymnasium_envs; "
            "print(gymnasium_envs.available(), gymnasium_envs.register_envs()); gymnasium_envs.make_env('trot')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, MUJOCO_GL="egl"))
    assert proc.stdout.strip() == "False ()", proc.stderr[-2000:]
    assert "ImportError: the gymnasium environments need gymnasium and shimmy" in proc.stderr


def test_check_env_passes_including_render_modes():
    env = gymnasium.make("laelaps_dmc/TrotEnergy-v0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)  # raises on a failed check
    messages = [str(w.message) for w in caught]
    # What remains are advice warnings (wrapped env, unbounded IMU Box, physical action units), no failures:
    assert not [m for m in messages if "close" in m or "not within" in m or "dtype" in m], messages
    env.close()


def test_spaces_and_the_observation_is_flatten_observation_of_the_dm_env():
    env = gymnasium.make("laelaps_dmc/Trot-v0")
    dm = suite.load("laelaps", "trot")
    spec = dm.action_spec()
    assert env.observation_space == gymnasium.spaces.Box(-np.inf, np.inf, (90,), np.float32)
    assert env.action_space.shape == (12,)
    np.testing.assert_array_equal(env.action_space.low, spec.minimum)
    np.testing.assert_array_equal(env.action_space.high, spec.maximum)
    obs, info = env.reset(seed=5)
    dm.random_state.seed(5)  # what shimmy does on reset(seed=5): composer's RandomState from the seed
    timestep = dm.reset()
    np.testing.assert_array_equal(obs, flatten_observation(timestep.observation))
    rng = np.random.default_rng(0)
    for _ in range(3):
        action = rng.uniform(spec.minimum, spec.maximum)
        obs, reward, terminated, truncated, info = env.step(action)
        timestep = dm.step(action)
        assert obs.dtype == np.float32 and obs in env.observation_space
        np.testing.assert_array_equal(obs, flatten_observation(timestep.observation))
        assert reward == timestep.reward and not terminated and not truncated
    # The task metrics are reachable through the adapter.
    assert env.unwrapped.task.metrics["distance"] == dm.task.metrics["distance"]


def test_shipped_policy_acts_on_the_gymnasium_observation():
    policy = load_policy(os.path.join(ROOT, "agents", "trot_energy", "policy.pt"))
    env = gymnasium.make("laelaps_dmc/TrotEnergy-v0")
    dm = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0})
    obs, _ = env.reset(seed=0)
    timestep = dm.reset()
    for _ in range(2):
        action = policy(obs)
        np.testing.assert_array_equal(action, policy(timestep.observation))
        assert action in env.action_space
        obs, *_ = env.step(action)
        timestep = dm.step(action)


def test_time_limit_truncates_and_a_fall_terminates():
    env = gymnasium.make("laelaps_dmc/Trot-v0", task_kwargs={"time_limit": 1.0})  # 2 agent steps
    env.reset(seed=0)
    mid = (env.action_space.low + env.action_space.high) / 2
    assert env.step(mid)[2:4] == (False, False)
    assert env.step(mid)[2:4] == (False, True)
    fall = gymnasium.make("laelaps_dmc/Trot-v0", task_kwargs={"fall_height": 1.0})  # the trunk is always "too low"
    fall.reset(seed=0)
    assert fall.step(mid)[2:4] == (True, False)


@pytest.mark.parametrize("task", ["trot_mech_energy", "trot_joint_accel", "treadmill_trot_energy"])
def test_every_other_id_makes_and_steps(task):
    env = gymnasium.make(gymnasium_envs.ENV_IDS[task])
    obs, _ = env.reset(seed=1)
    obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert obs.shape == (90,) and np.isfinite(reward)


def test_render_and_bad_arguments():
    env = gymnasium.make("laelaps_dmc/Trot-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 5
    assert env.metadata["render_fps"] == 2.0  # one frame per 0.5 s agent step
    with pytest.raises(ValueError, match="render_mode='human'.*laelaps_dmc.view"):
        gymnasium.make("laelaps_dmc/Trot-v0", render_mode="human")
    with pytest.raises(ValueError, match="no_such_weight"):
        gymnasium.make("laelaps_dmc/Trot-v0", task_kwargs={"no_such_weight": 1.0})
