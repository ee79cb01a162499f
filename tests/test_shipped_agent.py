"""The agents shipped in agents/<task>/ load safely, act inside the action bounds on their own task, and carry a
strict-JSON evaluation made on that task."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

import laelaps_dmc
from laelaps_dmc import suite

AGENTS = Path(__file__).resolve().parents[1] / "agents"
#: Every agents/<task>/ folder with a policy: one per reward variant the campaign has shipped.
SHIPPED = sorted(p.parent.name for p in AGENTS.glob("*/policy.pt"))


def test_the_paper_task_has_a_shipped_agent():
    assert "trot_energy" in SHIPPED, SHIPPED


@pytest.mark.parametrize("task", SHIPPED)
def test_shipped_policy_is_plain_data_and_trots(task):
    path = AGENTS / task / "policy.pt"
    torch.load(path, weights_only=True)  # no pickled code
    policy = laelaps_dmc.load_policy(path)
    env = suite.load("laelaps", task, task_kwargs={"random": 100})
    spec = env.action_spec()
    ts = env.reset()
    for _ in range(6):  # 3 s
        action = policy(ts.observation)
        assert action.shape == (12,)
        assert np.all(action >= spec.minimum - 1e-9) and np.all(action <= spec.maximum + 1e-9)
        ts = env.step(action)
        assert not ts.last()
    assert env.task.metrics["distance"] > 0.3


@pytest.mark.parametrize("task", SHIPPED)
def test_shipped_evaluation_is_of_this_policy_and_finite(task):
    """The evaluation next to the policy was made on the agent's own task, and every number in it is finite or an
    explicit null (strict JSON: no NaN)."""
    with open(AGENTS / task / "evaluation.json") as f:
        reports = json.loads(f.read(), parse_constant=lambda c: pytest.fail(f"{task}: {c} in evaluation.json"))
    (report,) = reports
    assert report["task"] == task
    assert len(report["episodes"]) >= 10
    assert json.loads((AGENTS / task / "config.json").read_text())["task"] == task  # trained on it, too
