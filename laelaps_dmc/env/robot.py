"""Laelaps II as a dm_control composer Entity (modelled on dm_control.locomotion.walkers.ant)."""

from __future__ import annotations

import importlib.resources
import os

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable

from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc.control.legs import ACTUATOR_JOINT_TYPES, LEGS  # noqa: F401  (the Entity's names, re-exported)

#: Default ankle-spring preload [N]: the Misumi extension spring's initial tension (docs/sources.md, Ankle spring).
ANKLE_PRELOAD = 123.6
#: Total robot mass [kg] (paper section 2.1).
TOTAL_MASS = 40.0


def asset_path(filename: str = "laelaps.xml") -> str:
    """Path of a file in `assets/`, both from a source checkout and after `pip install .`."""
    try:
        path = importlib.resources.files("laelaps_dmc.assets") / filename
        if path.is_file():
            return os.fspath(path)
    except ModuleNotFoundError:
        pass
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "assets", filename)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"Laelaps asset {filename!r} not found (looked in the laelaps_dmc.assets package and {path})")
    return path


def _check_leg(leg: str) -> str:
    if leg not in LEGS:
        raise ValueError(f"unknown leg name {leg!r}; expected one of {LEGS}")
    return leg


class Laelaps(composer.Entity):
    """The Laelaps II quadruped: closed-chain knees, passive spring ankles and the real drivetrain.

    Per leg: the hip motor turns the femur; the knee motor turns the transmission arm, coaxial with the hip, whose
    crank drives the rod pinned to the tibia crank (a parallelogram closed by an MJCF `connect` equality), so the
    tibia's absolute angle equals the arm angle. The foot hangs on a passive ankle hinge loaded by a spatial-tendon
    spring between tibia and heel, preloaded against the ankle's stop.
    """

    def _build(self, name: str = "laelaps", drivetrain: drivetrain_lib.DrivetrainSpec = None,
               ankle_preload: float = ANKLE_PRELOAD, total_mass: float = TOTAL_MASS):
        """Builds the MJCF.

        Args:
          name: model name (the namespace prefix of every element, e.g. "laelaps/RF_hip").
          drivetrain: a `Drivetrain`, overrides mapping, JSON path or None for the defaults.
          ankle_preload: initial tension of each ankle spring [N], >= 0.
          total_mass: mass of the whole robot [kg]; the trunk takes what the legs leave.
        """
        self._drivetrain = drivetrain_lib.load_drivetrain(drivetrain)
        if not np.isfinite(ankle_preload) or ankle_preload < 0:
            raise ValueError(f"ankle_preload={ankle_preload!r} must be a finite force >= 0 N")
        self._mjcf_root = mjcf.from_path(asset_path("laelaps.xml"))
        if name:
            self._mjcf_root.model = name
        # The file's free joint and standing height serve plain MuJoCo users (assets/scene.xml); composer's
        # add_free_entity gives the attached robot its own free joint at the attachment frame.
        self._mjcf_root.find("joint", "root").remove()
        self.trunk.pos = None
        self._apply_drivetrain()
        self._set_ankle_preload(float(ankle_preload))
        self._set_total_mass(float(total_mass))

    def _apply_drivetrain(self):
        dt = self._drivetrain
        for joints, unit in ((self.hip_joints, dt.hip), (self.knee_motor_joints, dt.knee)):
            for joint in joints:
                joint.armature = unit.armature
                joint.damping = unit.viscous_friction
                joint.frictionloss = unit.coulomb_friction
        for actuator, joint_type in zip(self.actuators, ACTUATOR_JOINT_TYPES):
            limit = dt.unit(joint_type).torque_limit
            actuator.ctrlrange = (-limit, limit)
            actuator.forcerange = (-limit, limit)

    def _set_ankle_preload(self, preload: float):
        # The spring rest length is the anchor distance at the ankle stop (q_ankle = 0) shortened by preload / k, so
        # the spring pulls the foot onto its stop with `preload` until the toe load overcomes it.
        for leg, tendon in zip(LEGS, self.ankle_springs):
            tibia_anchor = self._mjcf_root.find("site", f"{leg}_spring_tibia")
            heel_anchor = self._mjcf_root.find("site", f"{leg}_spring_heel")
            foot = self._mjcf_root.find("body", f"{leg}_foot")
            length_at_stop = np.linalg.norm(np.asarray(foot.pos) + heel_anchor.pos - tibia_anchor.pos)
            stiffness = tendon.stiffness if tendon.stiffness is not None else tendon.dclass.tendon.stiffness
            tendon.springlength = [length_at_stop - preload / float(np.atleast_1d(stiffness)[0])]

    def _set_total_mass(self, total_mass: float):
        legs_mass = sum(body.inertial.mass for body in self._mjcf_root.find_all("body") if body is not self.trunk)
        trunk_mass = total_mass - legs_mass
        if not np.isfinite(total_mass) or trunk_mass <= 0:
            raise ValueError(f"total_mass={total_mass!r} kg must exceed the legs' mass of {legs_mass:.3f} kg")
        self.trunk.inertial.mass = trunk_mass

    def _build_observables(self):
        return LaelapsObservables(self)

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @property
    def drivetrain(self) -> drivetrain_lib.Drivetrain:
        return self._drivetrain

    # --- elements -------------------------------------------------------------------------------------------------
    @composer.cached_property
    def trunk(self):
        return self._mjcf_root.find("body", "trunk")

    @property
    def root_body(self):
        return self.trunk

    @composer.cached_property
    def actuators(self):
        """8 motors in leg order (RF, RH, LF, LH), hip then knee per leg."""
        return tuple(self._mjcf_root.find("actuator", f"{leg}_{jt}") for leg in LEGS for jt in ("hip", "knee"))

    @composer.cached_property
    def actuated_joints(self):
        """The joints the actuators drive, in actuator order (hip hinge, knee-motor arm hinge)."""
        return tuple(a.joint for a in self.actuators)

    @composer.cached_property
    def hip_joints(self):
        return tuple(self._mjcf_root.find("joint", f"{leg}_hip") for leg in LEGS)

    @composer.cached_property
    def knee_motor_joints(self):
        """Transmission-arm hinges (coaxial with the hips): the arm angle is the tibia's absolute angle."""
        return tuple(self._mjcf_root.find("joint", f"{leg}_knee_motor") for leg in LEGS)

    @composer.cached_property
    def knee_joints(self):
        """Passive femur-tibia hinges (relative knee angle q_C = q_arm - q_hip)."""
        return tuple(self._mjcf_root.find("joint", f"{leg}_knee") for leg in LEGS)

    @composer.cached_property
    def rod_joints(self):
        return tuple(self._mjcf_root.find("joint", f"{leg}_rod_pin") for leg in LEGS)

    @composer.cached_property
    def ankle_joints(self):
        return tuple(self._mjcf_root.find("joint", f"{leg}_ankle") for leg in LEGS)

    @composer.cached_property
    def ankle_springs(self):
        return tuple(self._mjcf_root.find("tendon", f"{leg}_ankle_spring") for leg in LEGS)

    @composer.cached_property
    def knee_loops(self):
        return tuple(self._mjcf_root.find("equality", f"{leg}_knee_loop") for leg in LEGS)

    @composer.cached_property
    def knee_loop_sites(self):
        """(rod end, tibia crank) site pairs that the knee loops hold together."""
        return tuple((self._mjcf_root.find("site", f"{leg}_rod_end"), self._mjcf_root.find("site", f"{leg}_tibia_crank"))
                     for leg in LEGS)

    @composer.cached_property
    def toes(self):
        """Toe contact spheres."""
        return tuple(self._mjcf_root.find("geom", f"{leg}_toe") for leg in LEGS)

    @composer.cached_property
    def toe_sites(self):
        """End of the 0.35 m knee-to-toe virtual leg (the IK's toe point) with the ankle on its stop."""
        return tuple(self._mjcf_root.find("site", f"{leg}_toe") for leg in LEGS)

    @composer.cached_property
    def imu_site(self):
        return self._mjcf_root.find("site", "imu")

    @composer.cached_property
    def imu_sensors(self):
        """dict: velocimeter, gyro, accelerometer and framequat sensors of the trunk IMU."""
        return {kind: self._mjcf_root.find("sensor", f"imu_{kind}")
                for kind in ("velocity", "gyro", "accelerometer", "orientation")}

    @composer.cached_property
    def cameras(self):
        return tuple(self._mjcf_root.find_all("camera"))

    def leg_joints(self, leg: str):
        """(hip, knee_motor, knee, rod_pin, ankle) joints of one leg."""
        _check_leg(leg)
        return tuple(self._mjcf_root.find("joint", f"{leg}_{j}") for j in ("hip", "knee_motor", "knee", "rod_pin", "ankle"))

    def leg_actuators(self, leg: str):
        _check_leg(leg)
        return tuple(self._mjcf_root.find("actuator", f"{leg}_{jt}") for jt in ("hip", "knee"))

    # --- state helpers ----------------------------------------------------------------------------------------------
    def set_leg_pose(self, physics, q_hip, q_arm, q_ankle=0.0):
        """Sets every leg's joints consistently with the closed knee loop.

        Args:
          q_hip, q_arm: hip and knee-arm angles [rad], scalars or length-4 arrays in `LEGS` order.
          q_ankle: ankle angle [rad] (0 is the stop the spring preload holds the foot on).
        """
        q_hip = np.broadcast_to(np.asarray(q_hip, float), (4,))
        q_arm = np.broadcast_to(np.asarray(q_arm, float), (4,))
        q_ankle = np.broadcast_to(np.asarray(q_ankle, float), (4,))
        # The rod stays parallel to the femur, so its angle relative to the arm is q_hip - q_arm.
        physics.bind(self.hip_joints).qpos = q_hip
        physics.bind(self.knee_motor_joints).qpos = q_arm
        physics.bind(self.knee_joints).qpos = q_arm - q_hip
        physics.bind(self.rod_joints).qpos = q_hip - q_arm
        physics.bind(self.ankle_joints).qpos = q_ankle

    def total_mass(self, physics) -> float:
        return float(np.sum(physics.bind(self._mjcf_root.find_all("body")).mass))


def quat_to_rpy(quat):
    """Roll, pitch, yaw [rad] (intrinsic z-y-x) of a unit quaternion (w, x, y, z); works on (..., 4) arrays."""
    w, x, y, z = np.moveaxis(np.asarray(quat, dtype=float), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


class LaelapsObservables(composer.Observables):
    """Observables of Laelaps II: the trunk IMU (paper eq. 11) and the actuated joints."""

    @composer.observable
    def imu_velocity(self):
        """Trunk linear velocity in the IMU frame (v_x, v_y, v_z) [m/s]."""
        return observable.MJCFFeature("sensordata", self._entity.imu_sensors["velocity"])

    @composer.observable
    def imu_gyro(self):
        """Trunk angular velocity in the IMU frame (w_x, w_y, w_z) [rad/s]."""
        return observable.MJCFFeature("sensordata", self._entity.imu_sensors["gyro"])

    @composer.observable
    def imu_rpy(self):
        """Trunk roll, pitch, yaw (theta_x, theta_y, theta_z) [rad] from the IMU orientation."""
        sensor = self._entity.imu_sensors["orientation"]
        return observable.Generic(lambda physics: quat_to_rpy(physics.bind(sensor).sensordata))

    @composer.observable
    def imu_accelerometer(self):
        """Specific force at the IMU [m/s^2]."""
        return observable.MJCFFeature("sensordata", self._entity.imu_sensors["accelerometer"])

    @composer.observable
    def joint_positions(self):
        """Hip and knee-arm angles [rad], actuator order."""
        return observable.MJCFFeature("qpos", self._entity.actuated_joints)

    @composer.observable
    def joint_velocities(self):
        return observable.MJCFFeature("qvel", self._entity.actuated_joints)

    @property
    def imu(self):
        """The three observables of eq. (11), in its order."""
        return [self.imu_velocity, self.imu_gyro, self.imu_rpy]
