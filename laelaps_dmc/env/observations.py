"""The flat observation vector of eq. (11), shared by the TorchRL wrapper, policies and tools."""

from __future__ import annotations

from typing import Mapping

import numpy as np

#: Observation keys in the order of eq. (11): linear velocity, angular velocity, roll-pitch-yaw, each with its
#: 10-frame history (oldest first); then the optional step progress and last action.
IMU_KEYS = ("laelaps/imu_velocity", "laelaps/imu_gyro", "laelaps/imu_rpy")
STEP_PROGRESS_KEY = "step_progress"
LAST_ACTION_KEY = "last_action"
OPTIONAL_KEYS = (STEP_PROGRESS_KEY, LAST_ACTION_KEY)


def observation_keys(observation: Mapping[str, np.ndarray]):
    """The keys of `observation` that enter the flat vector, in order."""
    missing = [k for k in IMU_KEYS if k not in observation]
    if missing:
        raise ValueError(f"observation lacks {missing}; it has {sorted(observation)}")
    return IMU_KEYS + tuple(k for k in OPTIONAL_KEYS if k in observation)


def flatten_observation(observation: Mapping[str, np.ndarray]) -> np.ndarray:
    """Concatenates the eq. (11) observables, each flattened time-major, into one float32 vector (90; +1 with the step
    progress, + the action's size with the last action)."""
    return np.concatenate([np.asarray(observation[k], dtype=np.float32).ravel()
                           for k in observation_keys(observation)])
