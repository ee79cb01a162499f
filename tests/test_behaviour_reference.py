"""The architecture refactor kept the behaviour: the four paper tasks against the pre-refactor recording.

`tests/reference/pre_refactor.npz` was recorded by `tests/reference/record_pre_refactor.py` on the code before the
refactor (Trot computing controller, energy and reward itself). Same fixed explicit action, same seed, 8 agent steps:
the per-step rewards, reward channels and energies, and the MuJoCo state after the 8th step must agree to float
rounding.
"""

import os

import numpy as np
import pytest

from laelaps_dmc import suite

REFERENCE = os.path.join(os.path.dirname(__file__), "reference", "pre_refactor.npz")
#: Pre-refactor metric name -> today's (the metric schema renamed step quantities and the channels).
RENAMED = {
    "reward_x": "reward_x",
    "reward_y": "reward_y",
    "energy_mechanical": "step_energy_mechanical",
    "energy_electrical": "step_energy_electrical",
    "joint_accel_integral": "step_joint_accel_integral",
    "episode_distance": "distance",
}
#: The third reward channel: "reward_energy" held the joint-acceleration penalty before the refactor.
THIRD_CHANNEL = {"trot": None, "trot_energy": "reward_energy", "trot_mech_energy": "reward_energy",
                 "trot_joint_accel": "reward_joint_accel"}


@pytest.fixture(scope="module")
def reference():
    return dict(np.load(REFERENCE))


@pytest.mark.parametrize("task", sorted(THIRD_CHANNEL))
def test_paper_tasks_match_the_pre_refactor_recording(reference, task):
    env = suite.load("laelaps", task, task_kwargs={"random": int(reference["seed"])})
    env.reset()
    rows = {k: [] for k in list(RENAMED) + ["reward_energy", "rewards"]}
    for _ in range(len(reference[f"{task}/rewards"])):
        ts = env.step(reference["action"])
        m = env.task.metrics
        rows["rewards"].append(ts.reward)
        for old, new in RENAMED.items():
            rows[old].append(m[new])
        third = THIRD_CHANNEL[task]
        rows["reward_energy"].append(m[third] if third else 0.0)
    for key, values in rows.items():
        np.testing.assert_allclose(values, reference[f"{task}/{key}"], rtol=1e-12, atol=1e-12, err_msg=key)
    np.testing.assert_allclose(env.physics.data.qpos, reference[f"{task}/qpos"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(env.physics.data.qvel, reference[f"{task}/qvel"], rtol=0, atol=1e-8)
