"""Privileged state: what the simulator knows and the robot cannot sense, for an asymmetric critic.

With `TaskConfig.privileged_state` the task adds the observable `privileged_state`, a vector of `FIELDS` (sampled
with the IMU, latest sample only). The TorchRL side gives it to the critic alone (`laelaps_dmc.learning.agent`); the
actor, policy.pt and the ONNX export see only the IMU of eq. (11). MuJoCo Playground's locomotion environments split
their observations the same way (`state` for the actor, `privileged_state` for the critic), as do legged_gym's
`privileged_obs`: the critic only has to judge the action, so it may use what the robot cannot measure.
"""

from __future__ import annotations

from typing import Tuple

import numpy as np
from dm_control import mjcf

from laelaps_dmc.env.robot import quat_to_rpy

#: (name, size, unit, meaning) of each field, in the vector's order.
FIELDS: Tuple[Tuple[str, int, str, str], ...] = (
    ("trunk_velocity", 3, "m/s", "the trunk's linear velocity, world frame (exact)"),
    ("trunk_height", 1, "m", "trunk height above the ground under it"),
    ("roll_pitch", 2, "rad", "the trunk's roll and pitch (exact)"),
    ("toe_contacts", 4, "bool", "each toe touching the ground (LEGS order)"),
    ("ground_under_toes", 4, "m", "ground height under each toe minus the ground height under the trunk"),
    ("inclination", 1, "rad", "the arena's incline along +x"),
    ("randomization", 6, "1", "this episode's domain-randomisation factors: total mass, ground friction, mean K_T, "
                             "mean R, mean Kp, mean Kv (1 when off)"),
    ("push_force", 1, "100 N", "the lateral push acting now"),
    ("belt_speed", 1, "m/s", "the treadmill belt's speed (0 off a treadmill)"),
)
SIZE = sum(f[1] for f in FIELDS)
#: The observation key (a task observable: no entity prefix).
KEY = "privileged_state"


def privileged_state(task, physics) -> np.ndarray:
    """The `FIELDS` vector of `task` (a `laelaps_dmc.env.tasks.Trot`) now."""
    robot, arena = task.robot, task.arena
    trunk = physics.bind(robot.trunk)
    x, y, z = trunk.xpos
    ground = arena.ground_height(x, y)
    roll, pitch, _ = quat_to_rpy(physics.bind(robot.imu_sensors["orientation"]).sensordata)
    toe_ids = np.array(physics.bind(robot.toes).element_id).ravel()
    contact = physics.data.contact
    touching = set(contact.geom1[:physics.data.ncon]) | set(contact.geom2[:physics.data.ncon])
    toes_xpos = physics.bind(robot.toes).xpos
    draw = task.randomization_draw
    if draw is None:
        factors = np.ones(6)
    else:  # the total mass factor: the drawn masses over the nominal ones (each body scaled by its own factor)
        masses = np.array(physics.bind(robot.mjcf_model.find_all("body")).mass).ravel()
        factors = np.array([masses.sum() / (masses / draw.mass).sum(), draw.friction, draw.torque_constant.mean(),
                            draw.resistance.mean(), draw.kp.mean(), draw.kv.mean()])
    velocity = physics.bind(mjcf.get_frame_freejoint(robot.mjcf_model)).qvel[:3]  # world frame for a free joint
    return np.concatenate([
        velocity, [z - ground], [roll, pitch], [float(i in touching) for i in toe_ids],
        [arena.ground_height(p[0], p[1]) - ground for p in toes_xpos], [arena.inclination], factors,
        [trunk.xfrc_applied[1] / 100.0], [float(getattr(arena, "current_belt_speed", 0.0))]]).astype(np.float64)
