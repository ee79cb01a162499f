"""The agent shipped in agents/ loads safely and acts inside the action bounds."""

from pathlib import Path

import numpy as np
import torch

import laelaps_dmc
from laelaps_dmc import suite

AGENT = Path(__file__).resolve().parents[1] / "agents" / "trot_energy_sac" / "policy.pt"


def test_shipped_policy_is_plain_data_and_trots():
    torch.load(AGENT, weights_only=True)  # no pickled code
    policy = laelaps_dmc.load_policy(AGENT)
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 100})
    spec = env.action_spec()
    ts = env.reset()
    for _ in range(6):  # 3 s
        action = policy(ts.observation)
        assert action.shape == (12,)
        assert np.all(action >= spec.minimum - 1e-9) and np.all(action <= spec.maximum + 1e-9)
        ts = env.step(action)
        assert not ts.last()
    assert env.task.metrics["distance"] > 0.3
