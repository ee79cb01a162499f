"""Records the behaviour reference that `tests/test_behaviour_reference.py` checks the current code against.

It was run once on the code before the architecture refactor (git commit 73742d7, where `Trot` still computed the
controller, the energy and the reward itself):

    python tests/reference/record_pre_refactor.py tests/reference/pre_refactor.npz

For each of the four paper tasks: a fixed explicit action (not the nominal one; each leg a little different), a
fixed seed, 8 agent steps, and the per-step rewards, reward channels and energies, and the MuJoCo state (qpos,
qvel) after the 8th step. Do not re-run it on newer code: the file is the pre-refactor behaviour.
"""

import sys

import numpy as np

from laelaps_dmc import suite

TASKS = ("trot", "trot_energy", "trot_mech_energy", "trot_joint_accel")
SEED = 7
N_STEPS = 8
#: (x0, y0, a) per leg RF, LF, RH, LH [m]: inside the eq. (10) bounds, away from the nominal action.
ACTION = np.array([0.01, -0.50, 0.05,
                   -0.02, -0.51, 0.055,
                   0.015, -0.505, 0.045,
                   -0.01, -0.495, 0.05])
METRICS = ("reward_x", "reward_y", "reward_energy", "energy_mechanical", "energy_electrical",
           "joint_accel_integral", "episode_distance")


def record():
    out = {"action": ACTION, "seed": np.array(SEED)}
    for task in TASKS:
        env = suite.load("laelaps", task, task_kwargs={"random": SEED})
        env.reset()
        rewards, metrics = [], {k: [] for k in METRICS}
        for _ in range(N_STEPS):
            ts = env.step(ACTION)
            rewards.append(ts.reward)
            for k in METRICS:
                metrics[k].append(env.task.metrics[k])
        out[f"{task}/rewards"] = np.array(rewards)
        for k in METRICS:
            out[f"{task}/{k}"] = np.array(metrics[k])
        out[f"{task}/qpos"] = env.physics.data.qpos.copy()
        out[f"{task}/qvel"] = env.physics.data.qvel.copy()
    return out


if __name__ == "__main__":
    np.savez(sys.argv[1], **record())
