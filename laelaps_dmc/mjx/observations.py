"""The eq. (11) observation in JAX: the trunk IMU from the free joint and the flattened history of its frames.

The twins of the composer model's IMU sensors, `robot.quat_to_rpy` and `observations.flatten_observation`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from laelaps_dmc.mjx._jax import jnp

if TYPE_CHECKING:
    from laelaps_dmc.mjx.model import Layout

#: Per IMU sample: velocimeter (3), gyro (3), roll-pitch-yaw (3): the eq. (11) channels in `IMU_KEYS` order.
IMU_CHANNELS = 9


def quat_to_rpy(quat):
    """`robot.quat_to_rpy` in JAX."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return jnp.stack([roll, pitch, yaw], axis=-1)


def _quat_to_mat(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def imu(qpos, qvel, layout: Layout):
    """The trunk IMU (site `imu` at the trunk origin, aligned with it) from the free joint: velocimeter R^T v,
    gyro omega (the free joint's angular velocity is in the body frame), roll-pitch-yaw of the orientation.

    The same numbers as the MuJoCo sensors after `mj_step1` (a test checks it); computed here because
    `mjx.step` leaves `sensordata` at the state before its integration."""
    quat = qpos[layout.root_qpos + 3:layout.root_qpos + 7]
    quat = quat / jnp.linalg.norm(quat)
    v = qvel[layout.root_dof:layout.root_dof + 3]
    omega = qvel[layout.root_dof + 3:layout.root_dof + 6]
    return jnp.concatenate([_quat_to_mat(quat).T @ v, omega, quat_to_rpy(quat)])


def flat_observation(history):
    """The eq. (11) vector of a (history, 9) frame buffer: each IMU key's frames time-major, keys in `IMU_KEYS`
    order (`observations.flatten_observation`)."""
    h = history.shape[-2]
    return jnp.swapaxes(history.reshape(history.shape[:-2] + (h, 3, 3)), -3, -2).reshape(history.shape[:-2] + (-1,))
