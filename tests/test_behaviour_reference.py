"""The architecture refactor kept the behaviour: the four paper tasks against the pre-refactor recording.

`tests/reference/pre_refactor.npz` was recorded by `tests/reference/record_pre_refactor.py` on the code before the
refactor (Trot computing controller, energy and reward itself). Same fixed explicit action, same seed, 8 agent steps:
the per-step rewards, reward channels and energies, and the MuJoCo state after the 8th step must agree to float
rounding.

What "float rounding" allows, across x86-64 machines: the same code and wheels give last-bit differences between CPUs
(glibc picks FMA or non-FMA variants of sin, cos, exp at run time; numpy dispatches its SIMD loops by CPU, which
changes the order of the Simpson sums), and 8 agent steps (20000 `mj_step`s) amplify them. Measured on this suite's
trajectory: flipping the last bit of every qpos entry, at the start or at every agent step, moves the rewards and
energies by <= 7.5e-12 relative, qpos by <= 3e-11 relative and qvel by <= 1e-8 absolute; the recording machine and an
AMD EPYC differ by the same amounts (rewards 3.9e-12, joint_accel_integral 1.6e-12, qvel 2.1e-9). The tolerances are
100 times that spread: far above rounding on any machine, far below any change of the model or the code
(`test_the_tolerance_still_sees_a_micrometre_change` holds them to that).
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
#: 100 x the spread a last-bit difference of the state produces over the 8 steps (module docstring).
RTOL, ATOL = 1e-9, 1e-9          # the per-step rewards, channels, energies, distance
QPOS_ATOL = 1e-9                 # [m, rad, quaternion]: entries of order 0.1-1
QVEL_ATOL = 1e-6                 # [m/s, rad/s]: entries up to ~10, the fastest-amplified


@pytest.fixture(scope="module")
def reference():
    return dict(np.load(REFERENCE))


def _run(task, seed, action):
    """The recorded quantities of 8 agent steps of `task` with a fixed `action`, and the final qpos and qvel."""
    env = suite.load("laelaps", task, task_kwargs={"random": int(seed)})
    env.reset()
    rows = {k: [] for k in list(RENAMED) + ["reward_energy", "rewards"]}
    for _ in range(N_STEPS):
        ts = env.step(action)
        m = env.task.metrics
        rows["rewards"].append(ts.reward)
        for old, new in RENAMED.items():
            rows[old].append(m[new])
        third = THIRD_CHANNEL[task]
        rows["reward_energy"].append(m[third] if third else 0.0)
    return rows, env.physics.data.qpos.copy(), env.physics.data.qvel.copy()


def _assert_matches(reference, task, rows, qpos, qvel):
    for key, values in rows.items():
        np.testing.assert_allclose(values, reference[f"{task}/{key}"], rtol=RTOL, atol=ATOL, err_msg=key)
    np.testing.assert_allclose(qpos, reference[f"{task}/qpos"], rtol=0, atol=QPOS_ATOL, err_msg="qpos")
    np.testing.assert_allclose(qvel, reference[f"{task}/qvel"], rtol=0, atol=QVEL_ATOL, err_msg="qvel")


N_STEPS = 8


@pytest.mark.parametrize("task", sorted(THIRD_CHANNEL))
def test_paper_tasks_match_the_pre_refactor_recording(reference, task):
    assert len(reference[f"{task}/rewards"]) == N_STEPS
    _assert_matches(reference, task, *_run(task, reference["seed"], reference["action"]))


def test_the_tolerance_still_sees_a_micrometre_change(reference):
    """One leg's ellipse centre moved by 1 micrometre is a different behaviour, and the tolerances must say so."""
    action = np.array(reference["action"], dtype=float)
    action[0] += 1e-6  # x0 of the first leg [m]
    with pytest.raises(AssertionError):
        _assert_matches(reference, "trot_energy", *_run("trot_energy", reference["seed"], action))
