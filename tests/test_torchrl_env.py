"""The TorchRL environment, the SAC pieces, policy files and the replay buffer's checkpoint state."""

import os

import numpy as np
import pytest
import torch
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from laelaps_dmc.learning import agent, checkpoints
from laelaps_dmc import load_policy, suite
from laelaps_dmc.learning import policy as policy_lib
from laelaps_dmc.learning import torchrl_env
from laelaps_dmc.env.observations import IMU_KEYS, flatten_observation
from laelaps_dmc.learning.torchrl_env import METRICS_KEY, make_env

SHORT = {"time_limit": 2.0}  # 4 agent steps


def _record_timesteps(env):
    """Wraps the composer env's step so the dm_env TimeSteps behind the TorchRL steps can be compared."""
    inner = env.base_env.composer_env
    original, record = inner.step, []

    def step(action):
        ts = original(action)
        record.append((np.array(action), ts))
        return ts
    inner.step = step
    return record


@pytest.mark.parametrize("task", [t for _, t in suite.ALL_TASKS])
def test_check_env_specs_on_every_task(task):
    env = make_env(task, seed=0, task_kwargs=SHORT)
    check_env_specs(env)
    obs_spec = env.observation_spec
    assert obs_spec["observation"].shape == (90,) and obs_spec["observation"].dtype == torch.float32
    assert set(obs_spec[METRICS_KEY].keys()) >= {"energy_total", "distance", "cost_of_transport", "success"}
    assert not any(k in obs_spec.keys() for k in IMU_KEYS)  # concatenated into "observation"
    assert torch.all(env.action_spec.space.low == -1) and torch.all(env.action_spec.space.high == 1)
    env.close()


def test_observation_and_metrics_match_the_dm_env_side():
    env = make_env("trot_energy", seed=3)
    record = _record_timesteps(env)
    td = env.reset()
    actions = torch.linspace(-0.3, 0.3, 12)
    for i in range(3):
        td["action"] = actions * (-1) ** i
        td = env.step(td)
        action, ts = record[-1]
        # eq. (11) order, time-major within each key: the same vector as flatten_observation
        np.testing.assert_array_equal(td["next", "observation"].numpy(), flatten_observation(ts.observation))
        low, high = torchrl_env.physical_action_bounds(env)
        np.testing.assert_allclose(action, torchrl_env.physical_action(td["action"].numpy(), low, high), atol=1e-6)
        metrics = env.base_env.composer_env.task.metrics
        for key, value in metrics.items():
            np.testing.assert_allclose(td["next", METRICS_KEY, key].item(), value, rtol=1e-6, atol=1e-6,
                                       equal_nan=True)
        assert td["next", "reward"].item() == pytest.approx(ts.reward, rel=1e-6, abs=1e-6)
        assert not td["next", "done"].item()
        td = td["next"].clone()
    env.close()


def test_time_limit_is_truncated_and_a_fall_is_terminated():
    env = make_env("trot", seed=0, task_kwargs={"time_limit": 1.0})  # 2 agent steps
    # The mid action (close to the nominal trot) cannot fall in 1 s; random actions sometimes do.
    rollout = env.rollout(10, policy=lambda td: td.set("action", torch.zeros(12)), break_when_any_done=True)
    assert rollout.shape == (2,)
    assert rollout["next", "truncated"][-1].item() and not rollout["next", "terminated"][-1].item()
    assert rollout["next", "step_count"][-1].item() == 2
    env.close()
    fall = make_env("trot", seed=0, task_kwargs={"fall_height": 1.0})  # the trunk is always "too low"
    rollout = fall.rollout(10, break_when_any_done=True)
    assert rollout.shape == (1,)
    assert rollout["next", "terminated"][-1].item() and not rollout["next", "truncated"][-1].item()
    assert rollout["next", METRICS_KEY, "fallen"][-1].item() == 1.0
    fall.close()


def test_unknown_task_is_a_clear_error():
    with pytest.raises(ValueError, match="valid tasks"):
        make_env("gallop")


def _policy_file(tmp_path, actor, env):
    low, high = torchrl_env.physical_action_bounds(env)
    data = policy_lib.policy_data(task_name="trot_energy", obs_dim=90, action_dim=12, observation_keys=IMU_KEYS,
                                  action_low=low, action_high=high, actor_mlp=actor.module[0].module[0],
                                  hidden_sizes=[256, 256], activation="relu", config={"seed": 0}, step=7)
    path = tmp_path / "policy.pt"
    torch.save(data, path)
    return path


def test_policy_file_agrees_with_the_torchrl_actor(tmp_path):
    torch.manual_seed(0)
    env = make_env("trot_energy", seed=1)
    record = _record_timesteps(env)
    actor, _ = agent.make_agent(env)
    path = _policy_file(tmp_path, actor, env)
    assert torch.load(path, weights_only=True)["format"] == policy_lib.POLICY_FORMAT
    policy = load_policy(path)
    assert policy.task_name == "trot_energy" and policy.config == {"seed": 0}
    low, high = torchrl_env.physical_action_bounds(env)
    np.testing.assert_array_equal(policy.action_low, low)
    np.testing.assert_array_equal(policy.action_high, high)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(3, actor, break_when_any_done=False)
    for i, (sent, ts) in enumerate(record):
        expected = policy(rollout[i]["observation"].numpy())  # from the flat vector
        np.testing.assert_allclose(sent, expected, atol=1e-5)  # what the TorchRL actor made the env do
        if i + 1 < len(record):  # and from the dm_env observation dict the env returned
            np.testing.assert_allclose(policy(ts.observation), policy(rollout[i + 1]["observation"].numpy()),
                                       atol=1e-6)
        action = policy(ts.observation)
        assert action.dtype == np.float64 and action.shape == (12,)
        assert np.all(action >= low) and np.all(action <= high)
    env.close()


def test_policy_actions_stay_in_bounds_and_bad_files_fail_clearly(tmp_path):
    env = make_env("trot_energy", seed=1)
    actor, _ = agent.make_agent(env)
    with torch.no_grad():
        for p in actor.parameters():
            p.mul_(50.0)  # saturate the tanh
    policy = load_policy(_policy_file(tmp_path, actor, env))
    for obs in np.random.default_rng(0).normal(0, 10, (20, 90)):
        action = policy(obs)
        assert np.all(action >= policy.action_low) and np.all(action <= policy.action_high)
    with pytest.raises(ValueError, match="expects 90"):
        policy(np.zeros(91))
    with pytest.raises(FileNotFoundError, match="nope.pt"):
        load_policy(tmp_path / "nope.pt")
    data = (tmp_path / "policy.pt").read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated.pt"):
        load_policy(tmp_path / "truncated.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a laelaps_dmc policy"):
        load_policy(tmp_path / "other.pt")
    env.close()


def test_replay_undo_log_restores_a_wrapped_buffer(tmp_path):
    """A kill between buffer writes and the next checkpoint: the resumed buffer equals the checkpoint's."""
    from tensordict import TensorDict

    def rows(start, n):
        return TensorDict({"observation": torch.arange(start, start + n, dtype=torch.float32)[:, None].expand(n, 3),
                           "next": {"reward": torch.arange(start, start + n, dtype=torch.float32)[:, None]}},
                          batch_size=[n])
    scratch = str(tmp_path / "rb")
    rb = agent.make_replay_buffer(10, 4, scratch_dir=scratch)
    rb.extend(rows(0, 8))
    rb.extend(rows(8, 6))  # wrapped: cursor 4
    expected = rb[:].select("observation", ("next", "reward")).clone()
    state = checkpoints.replay_state(rb, window=5, scratch_dir=scratch)
    torch.save(state, tmp_path / "state.pt")
    rb.extend(rows(100, 5))  # written after the checkpoint, then "killed"
    del rb
    state = torch.load(tmp_path / "state.pt", weights_only=True)
    fresh = agent.make_replay_buffer(10, 4, scratch_dir=scratch, existing=True)
    checkpoints.restore_replay(fresh, state, scratch)
    assert len(fresh) == 10 and fresh._writer._cursor == 4  # pylint: disable=protected-access
    got = fresh[:].select("observation", ("next", "reward"))
    assert (got == expected).all()
    fresh.extend(rows(200, 1))  # writes continue at the checkpoint's cursor
    assert fresh[4]["observation"][0].item() == 200
    assert os.path.isdir(scratch)


@pytest.mark.parametrize("option, size", [("step_progress", 91), ("observe_last_action", 102)])
def test_optional_observations_are_appended(option, size):
    env = make_env("trot", seed=0, task_kwargs={option: True, **SHORT})
    check_env_specs(env)
    assert env.observation_spec["observation"].shape == (size,)
    record = _record_timesteps(env)
    td = env.rand_step(env.reset())
    np.testing.assert_array_equal(td["next", "observation"].numpy(), flatten_observation(record[-1][1].observation))
    env.close()
