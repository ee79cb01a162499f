"""The asymmetric critic: the task's privileged state says what the simulator knows, the critic reads it, and the
actor (so policy.pt and the export) reads only the IMU of eq. (11)."""

import numpy as np
import pytest
import torch

from laelaps_dmc import suite
from laelaps_dmc.env import privileged
from laelaps_dmc.learning import agent as agent_lib, torchrl_env


def _fields(vector):
    out, i = {}, 0
    for name, size, _, _ in privileged.FIELDS:
        out[name] = vector[i:i + size]
        i += size
    assert i == len(vector) == privileged.SIZE
    return out


def test_the_privileged_state_is_what_the_simulator_knows():
    env = suite.load("laelaps", "slope_trot_energy",
                     task_kwargs={"random": 0, "slope": 5.0, "privileged_state": True, "randomize_friction": 0.3})
    ts = env.reset()
    f = _fields(ts.observation[privileged.KEY])
    assert f["inclination"][0] == pytest.approx(np.deg2rad(5.0))
    assert f["randomization"][1] == pytest.approx(env.task.randomization_draw.friction)
    assert np.sum(f["toe_contacts"]) >= 2  # the home stance stands on its toes (a diagonal pair at least)
    assert np.allclose(f["trunk_velocity"], 0.0, atol=1e-6) and f["belt_speed"][0] == 0.0
    for _ in range(3):
        ts = env.step(env.task.nominal_action)
    f = _fields(ts.observation[privileged.KEY])
    free = env.physics.bind(env.task.robot.trunk)
    assert f["trunk_velocity"][0] > 0.05  # trotting uphill toward +x
    assert f["trunk_height"][0] == pytest.approx(free.xpos[2] - env.task.arena.ground_height(*free.xpos[:2]))
    assert 1.0 <= np.sum(f["toe_contacts"]) <= 4.0
    # On the treadmill it carries the belt speed, with pushes the force acting now.
    belt = suite.load("laelaps", "treadmill_trot_energy", task_kwargs={"random": 0, "privileged_state": True})
    assert _fields(belt.reset().observation[privileged.KEY])["belt_speed"][0] == pytest.approx(0.25)


def test_without_the_option_the_observation_is_the_papers():
    ts = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0}).reset()
    assert privileged.KEY not in ts.observation


def test_the_critic_reads_the_privileged_state_and_the_actor_does_not():
    env = torchrl_env.make_env("trot_energy", 0, task_kwargs={"privileged_state": True, "time_limit": 2.0})
    actor, qvalue = agent_lib.make_agent(env)
    assert list(actor.in_keys) == [torchrl_env.OBSERVATION_KEY]
    assert agent_lib.PRIVILEGED_KEY in qvalue.in_keys
    td = env.rollout(3)
    with torch.no_grad():
        q = qvalue(td.clone())["state_action_value"]
        altered = td.clone()
        altered[agent_lib.PRIVILEGED_KEY] = altered[agent_lib.PRIVILEGED_KEY] + 1.0
        assert not torch.allclose(qvalue(altered)["state_action_value"], q)
        from torchrl.envs.utils import ExplorationType, set_exploration_type
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            torch.testing.assert_close(actor(altered.clone())["action"], actor(td.clone())["action"])
    plain = torchrl_env.make_env("trot_energy", 0, task_kwargs={"time_limit": 2.0})
    _, plain_q = agent_lib.make_agent(plain)
    assert agent_lib.PRIVILEGED_KEY not in plain_q.in_keys
