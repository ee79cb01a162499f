"""benchmarks/reward_channels.py: the channels it reads are the reward's terms, so per step they sum to the reward,
and a cost whose weight is 0 is absent."""

import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import reward_channels  # noqa: E402

KWARGS = {"time_limit": 2.0}


def test_the_channels_sum_to_the_step_reward():
    steps = reward_channels.channel_steps("trot_energy", dict(KWARGS, w_torque_limit=2.0, w_fall=5.0),
                                          "nominal", [100])
    assert set(steps) == {"total", "x", "y", "energy", "fall", "torque_limit"}
    assert len(steps["total"]) == 4
    parts = sum(v for k, v in steps.items() if k != "total")
    np.testing.assert_allclose(parts, steps["total"], rtol=1e-9, atol=1e-9)
    assert "| torque_limit |" in reward_channels.table(steps)


def test_a_zero_weight_cost_has_no_channel():
    steps = reward_channels.channel_steps("trot_energy", KWARGS, "nominal", [100])
    assert "torque_limit" not in steps and "fall" not in steps


@pytest.mark.parametrize("argv", [["--seeds", "x"], ["--seeds", "5-1"], ["--task_kwargs", "[1]"],
                                  ["--task", "walk"]])
def test_bad_arguments_are_refused(argv):
    with pytest.raises(SystemExit):
        reward_channels.main(argv)
