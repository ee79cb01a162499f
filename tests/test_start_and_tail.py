"""benchmarks/start_and_tail.py: a constant gait's start and tail are the gait itself, so its three rows agree; a
policy whose start differs from its tail is spliced as it says."""

import json
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import start_and_tail  # noqa: E402

KWARGS = {"time_limit": 2.0}


def test_a_constant_gait_is_its_own_start_and_tail():
    args = start_and_tail.parse(["--policy", f"constant:{ROOT}/agents/tuned_gait/gait.json", "--episodes", "2",
                                 "--start_steps", "2", "--task_kwargs", json.dumps(KWARGS)])
    out = start_and_tail.run(args)
    rows = list(out["rows"].values())
    assert all(r == rows[0] for r in rows[1:])
    assert np.allclose(out["tail_action_std"], 0.0)
    assert "| policy's start, then the constant |" in start_and_tail.table(out)


def test_an_episode_acts_what_it_is_given_at_each_step():
    r = start_and_tail.episode("trot_energy", KWARGS, 100, lambda k, obs: np.asarray(
        [-0.04, -0.52, 0.06] * 4) + (0.01 if k < 2 else 0.0))
    assert r["actions"].shape == (4, 12)
    assert np.allclose(r["actions"][:2, 0], -0.03) and np.allclose(r["actions"][2:, 0], -0.04)


@pytest.mark.parametrize("argv", [["--episodes", "1"], ["--start_steps", "-1"], ["--task", "walk"],
                                  ["--task_kwargs", "[1]"]])
def test_bad_arguments_are_refused(argv):
    with pytest.raises(SystemExit):
        start_and_tail.parse(["--policy", "nominal", *argv])
