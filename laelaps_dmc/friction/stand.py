"""The simulated friction test stand: Laelaps II hung in the air with one actuation unit driven, the others held.

The paper measured each actuation unit on its own. On the MuJoCo model the same isolation comes from welding the
trunk to the world (`hung_robot`: no free joint, nothing touches the ground) and holding every other actuated joint
by a stiff PV loop at the physics rate (`TestStand`), with the driven joint's travel kept clear of its own range and
of the passive knee's limits. Each `TestStand.step` can record the driven dof's velocity [rad/s], the actuator
torque [N m], that torque less the model's known non-friction loads [N m] and MuJoCo's frictionloss force [N m]; the
constant-velocity protocol that turns these records into samples is `friction.experiment`.
"""

from __future__ import annotations

from typing import Optional

import mujoco
import numpy as np
from dm_control import composer, mjcf

from laelaps_dmc.control import controller
from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc.env import scene
from laelaps_dmc.env.robot import LEGS, Laelaps

#: Physics step [s]: the scene's, so the stand simulates like the task suite.
SIM_TIMESTEP = scene.timestep()
#: Distance kept from the passive knee's limits (0 ... 1.57 rad) and from the actuated joints' +-1.25 rad [rad].
LIMIT_MARGIN = 0.15
#: Angles of the held joints [rad]: the arm during the hip experiment, the hip during the knee experiment.
HOLD_ARM_FOR_HIP = 0.5
HOLD_HIP_FOR_KNEE = -0.3
#: Added to each joint's armature for the PV gains [kg m^2]: the armature dominates, the links add a little.
LINK_INERTIA = 0.01


def _sweep_range(joint: str):
    """(low, high) travel of the driven joint [rad], clear of its +-1.25 rad range and of the passive-knee limits."""
    knee_lo, knee_hi = 0.0 + LIMIT_MARGIN, 1.57 - LIMIT_MARGIN   # passive knee q_knee = q_arm - q_hip
    own_lo, own_hi = -1.25 + LIMIT_MARGIN, 1.25 - LIMIT_MARGIN
    if joint == "hip":
        lo, hi = HOLD_ARM_FOR_HIP - knee_hi, HOLD_ARM_FOR_HIP - knee_lo
    else:
        lo, hi = HOLD_HIP_FOR_KNEE + knee_lo, HOLD_HIP_FOR_KNEE + knee_hi
    return max(lo, own_lo), min(hi, own_hi)


def _travel(joint: str, max_travel: Optional[float]):
    """`_sweep_range`, shortened to `max_travel` [rad] about its middle when given (slow-speed probes)."""
    lo, hi = _sweep_range(joint)
    if max_travel is not None and max_travel < hi - lo:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5 * max_travel, mid + 0.5 * max_travel
    return lo, hi


def hung_robot(drivetrain: drivetrain_lib.Drivetrain, timestep: float = SIM_TIMESTEP, gravity: bool = False):
    """(robot, physics) of Laelaps hung in the air: attached to a bare composer Arena without a free joint, so the
    trunk is welded to the world and nothing touches the ground; the scene's solver options, gravity optional."""
    arena = composer.Arena()
    robot = Laelaps(drivetrain=drivetrain)
    arena.attach(robot)
    scene.apply_options(arena.mjcf_model, timestep=timestep, gravity=None if gravity else "0 0 0")
    return robot, mjcf.Physics.from_mjcf_model(arena.mjcf_model)


class TestStand:
    """The hung robot under PV joint control at the physics rate: one joint is driven, the others hold their pose.

    The driven joint is `joint` ("hip", or "knee": the unit driving the transmission arm `<leg>_knee_motor`) of
    `leg`; it starts at the low end `lo` of its travel [rad]. Gains kp = J w^2 [N m/rad], kv = 2 J w [N m s/rad]
    (critically damped at w = `natural_frequency` [rad/s], J = armature + `LINK_INERTIA`).
    """

    __test__ = False  # not a pytest class

    def __init__(self, joint: str, leg: str, drivetrain: drivetrain_lib.Drivetrain, timestep: float = SIM_TIMESTEP,
                 gravity: bool = False, natural_frequency: float = 120.0, max_travel: Optional[float] = None):
        self.timestep = timestep
        self.robot, self.physics = hung_robot(drivetrain, timestep, gravity)
        self._m, self._d = self.physics.model.ptr, self.physics.data.ptr
        leg_index = LEGS.index(leg)
        self.driven = (self.robot.hip_joints if joint == "hip" else self.robot.knee_motor_joints)[leg_index]
        actuated = list(self.robot.actuated_joints)
        self._k = actuated.index(self.driven)
        jnt = self.physics.bind(actuated)
        self._dof = np.asarray(jnt.dofadr, dtype=int)
        self._qadr = np.asarray(jnt.qposadr, dtype=int)
        self._d_dof = int(self._dof[self._k])
        self._inertia = np.asarray(jnt.armature, dtype=float) + LINK_INERTIA
        self._kp = self._inertia * natural_frequency**2
        self._kv = 2.0 * self._inertia * natural_frequency
        self._limit = np.asarray(self.physics.bind(self.robot.actuators).ctrlrange, dtype=float)[:, 1]
        self._fric_type = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
        self._tau = np.empty(len(actuated))

        self.lo, self.hi = _travel(joint, max_travel)
        q_hip, q_arm = np.full(4, 0.0), np.full(4, HOLD_ARM_FOR_HIP)
        if joint == "hip":
            q_hip[leg_index] = self.lo
        else:
            q_hip[leg_index], q_arm[leg_index] = HOLD_HIP_FOR_KNEE, self.lo
        self.robot.set_leg_pose(self.physics, q_hip, q_arm)
        self.physics.forward()
        self._q_hold = self.physics.data.qpos[self._qadr].copy()

    def step(self, q_des: float, v_des: float, a_des: float = 0.0, record: bool = False):
        """One physics step with the driven joint's target angle [rad], velocity [rad/s], acceleration [rad/s^2].

        Returns None, or with `record` (qdot [rad/s], actuator torque [N m], actuator torque less the model's known
        non-friction loads [N m], the frictionloss force opposing the motion [N m]) of the driven dof.
        """
        m, d, k, dof = self._m, self._d, self._k, self._d_dof
        q_target = self._q_hold.copy()
        v_target = np.zeros_like(q_target)
        q_target[k], v_target[k] = q_des, v_des
        tau = controller.pv_torque(q_target, v_target, d.qpos[self._qadr], d.qvel[self._dof], self._kp, self._kv,
                                   self._limit, out=self._tau)
        # Acceleration feed-forward J a (shorter ramp transients): the stand's addition to the PV law.
        tau[k] = min(max(tau[k] + self._inertia[k] * a_des, -self._limit[k]), self._limit[k])
        d.ctrl[:] = tau
        qdot = float(d.qvel[dof])
        mujoco.mj_step(m, d)  # the forces below belong to the state the step started from (qdot above)
        if not record:
            return None
        rows = np.flatnonzero((d.efc_type[:d.nefc] == self._fric_type) & (d.efc_id[:d.nefc] == dof))
        f_fric = float(d.efc_force[rows].sum()) if rows.size else 0.0
        act = float(d.qfrc_actuator[dof])
        known = float(d.qfrc_bias[dof] - d.qfrc_spring[dof] - (d.qfrc_constraint[dof] - f_fric))
        return qdot, act, act - known, -f_fric

    def hold(self, duration: float, q_target: float) -> None:
        """Holds the driven joint at `q_target` [rad] for `duration` [s]."""
        for _ in range(int(round(duration / self.timestep))):
            self.step(q_target, 0.0)
