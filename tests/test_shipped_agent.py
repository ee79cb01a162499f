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


def _trained_on(folder):
    """(task, task_kwargs) the agent was trained and evaluated with (its config.json). The folder names the task
    family: agents/trot_energy_gains/ was trained on trot_cot_gains, the same action, physics and metrics under the
    reward that prices the CoT."""
    config = json.loads((AGENTS / folder / "config.json").read_text())
    return config["task"], dict(config.get("task_kwargs") or {})


#: Folder-name suffixes that say how an agent of the task before them was made (agents/trot_energy_from_scratch/: a
#: trot_energy agent learned from a random actor, on trot_cot, the same physics and episodes).
HOW_MADE = ("_from_scratch",)


def _folder_task(folder):
    """The suite task a folder names: the folder itself, or the task before a HOW_MADE suffix."""
    for suffix in HOW_MADE:
        if folder.endswith(suffix):
            return folder[: -len(suffix)]
    return folder


def test_the_paper_task_has_a_shipped_agent():
    assert "trot_energy" in SHIPPED, SHIPPED


@pytest.mark.parametrize("folder", SHIPPED)
def test_shipped_policy_is_plain_data_and_trots(folder):
    path = AGENTS / folder / "policy.pt"
    torch.load(path, weights_only=True)  # no pickled code
    policy = laelaps_dmc.load_policy(path)
    task, task_kwargs = _trained_on(folder)
    env = suite.load("laelaps", task, task_kwargs={"random": 100, **task_kwargs})
    spec = env.action_spec()
    # The task the folder names takes the same action (the name a user looks for is a task of the suite).
    assert suite.load("laelaps", _folder_task(folder), task_kwargs=task_kwargs).action_spec().shape == spec.shape
    ts = env.reset()
    for _ in range(6):  # 3 s
        action = policy(ts.observation)
        assert action.shape == spec.shape
        assert np.all(action >= spec.minimum - 1e-9) and np.all(action <= spec.maximum + 1e-9)
        ts = env.step(action)
        assert not ts.last()
    assert env.task.metrics["distance"] > 0.3


@pytest.mark.parametrize("folder", SHIPPED)
def test_shipped_evaluation_is_of_this_policy_and_finite(folder):
    """The evaluation next to the policy was made on the task the agent was trained on or the one its folder names
    (the same physics and episodes), and every number in it is finite or an explicit null (strict JSON: no NaN)."""
    with open(AGENTS / folder / "evaluation.json") as f:
        reports = json.loads(f.read(), parse_constant=lambda c: pytest.fail(f"{folder}: {c} in evaluation.json"))
    (report,) = reports
    task, _ = _trained_on(folder)
    assert report["task"] in (task, _folder_task(folder))
    assert len(report["episodes"]) >= 10
