"""Trotting tasks for Laelaps II: the multi-rate control stack, the reward variants and the episode rules.

The control stack of the paper's Fig. 4, all owned by the Task:
  * physics at 5 kHz (`physics_timestep` = 0.2 ms);
  * the half-ellipse planner (eqs. 3-5), inverse kinematics and the PV joint controllers at 500 Hz
    (`pv_timestep` = 2 ms, every 10 physics steps, the torque held in between);
  * the agent at 2 Hz (`control_timestep` = 0.5 s): one action (eq. 10) at every touchdown / liftoff.

The action is constant over an agent step and the planner is open-loop in time, so the joint targets of all 250
ticks of a step are computed at once in `before_step`; each tick then only runs the PV feedback (`control_tick`).
"""

from __future__ import annotations

import types
from typing import Optional

import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable
from dm_env import specs

from laelaps_dmc import energy, kinematics
from laelaps_dmc.arenas import Floor
from laelaps_dmc.planner import TrotPlanner
from laelaps_dmc.robot import ACTUATOR_JOINT_TYPES, LEGS, Laelaps, quat_to_rpy

#: Energy terms of the reward variants (paper section 4 compares them).
ENERGY_TERMS = ("total", "mechanical", "none", "joint_accel")

#: Action bounds per leg (x0, y0, a) [m]: the ellipse centre stays under the hip within +-0.10 m and between 0.58 m
#: and 0.45 m below it; a <= 0.10 m. Toe targets beyond the IK annulus (0.444..0.598 m from the hip) are projected.
ACTION_LOWER_PER_LEG = np.array([-0.10, -0.58, 0.0])
ACTION_UPPER_PER_LEG = np.array([0.10, -0.45, 0.10])
#: The constant trotting action of `nominal_action` (x0, y0, a) per leg [m].
NOMINAL_LEG_ACTION = np.array([-0.04, -0.52, 0.06])
ACTION_NAMES = tuple(f"{leg}/{p}" for leg in LEGS for p in ("x0", "y0", "a"))
#: Keys of `Trot.metrics` (the same after a reset and after every agent step; consumers build specs from them).
METRIC_KEYS = ("energy_mechanical", "energy_electrical", "energy_total", "episode_energy_total",
               "episode_energy_mechanical", "episode_energy_electrical", "episode_distance", "cost_of_transport",
               "reward_x", "reward_y", "reward_energy", "reward", "ik_clipped", "joint_accel_integral",
               "lateral_position", "speed", "fallen", "success")

#: PV gains (hip, knee) at 500 Hz: stiffness [N m / rad] and damping [N m s / rad]; see BUILD_NOTES.md.
DEFAULT_KP = (2000.0, 2000.0)
DEFAULT_KV = (40.0, 60.0)


def _check_positive(name, value):
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name}={value!r} must be a finite number > 0")
    return float(value)


class Trot(composer.Task):
    """Trot forward to a goal `goal_distance` ahead with the paper's reward (eqs. 7-9) or one of its variants.

    Reward per agent step: rew_tot = rew_x + rew_y + rew_en (eq. 9) with
      rew_x = w_x |x_now - x_prev|, rew_y = -w_y (|y_now| - |y_prev|) (eq. 8),
      rew_en = -w_en E / (max(dx_ep, 0) + eps) (eq. 7),
    where E is this step's E_tot (`energy_term="total"`), E_act (`"mechanical"`), nothing (`"none"`), or, for
    `"joint_accel"`, rew_en = -w_acc * integral of sum_i qddot_i^2 dt over the 8 actuated joints (the joint-
    acceleration penalty of the paper's refs [3], [8], in the form and weight of Liang et al.'s `dof_acc`,
    motors_and_cot.md C.5). x is along the goal direction (+x), y lateral, both of the trunk, measured relative to
    the belt surface on a Treadmill.
    """

    def __init__(self, arena=None, robot: Optional[Laelaps] = None, *, energy_term: str = "total",
                 w_x: float = 35.0, w_y: float = 15.0, w_en: float = 3e-4, w_acc: float = 2.5e-7, eps: float = 0.05,
                 goal_distance: float = 4.0, time_limit: float = 30.0, physics_timestep: float = 0.0002,
                 pv_timestep: float = 0.002, control_timestep: float = 0.5, observation_period: float = 0.05,
                 history: int = 10, kp=DEFAULT_KP, kv=DEFAULT_KV, drivetrain=None, T_sw: float = 0.5,
                 T_st: float = 0.5, b: float = 0.04, dir_leg: int = 0, step_progress: bool = False,
                 init_yaw_noise: float = 0.02, fall_height: float = 0.30, fall_angle: float = 0.6):
        if energy_term not in ENERGY_TERMS:
            raise ValueError(f"energy_term={energy_term!r}; expected one of {ENERGY_TERMS}")
        self._energy_term = energy_term
        self._w_x = float(w_x)
        self._w_y = float(w_y)
        self._w_en = float(w_en)
        self._w_acc = float(w_acc)
        for name, w in (("w_x", w_x), ("w_y", w_y), ("w_en", w_en), ("w_acc", w_acc)):
            if not np.isfinite(w) or w < 0:
                raise ValueError(f"{name}={w!r} must be a finite weight >= 0")
        self._eps = _check_positive("eps", eps)
        self._goal_distance = _check_positive("goal_distance", goal_distance)
        self._time_limit = _check_positive("time_limit", time_limit)
        self._fall_height = _check_positive("fall_height", fall_height)
        self._fall_angle = _check_positive("fall_angle", fall_angle)
        if not np.isfinite(init_yaw_noise) or init_yaw_noise < 0:
            raise ValueError(f"init_yaw_noise={init_yaw_noise!r} must be a finite angle >= 0 rad")
        self._init_yaw_noise = float(init_yaw_noise)

        self._arena = arena if arena is not None else Floor()
        self._robot = robot if robot is not None else Laelaps(drivetrain=drivetrain)
        if robot is not None and drivetrain is not None:
            raise ValueError("pass `drivetrain` either to the Laelaps robot or to the task, not both")
        self._arena.add_free_entity(self._robot)
        self._planner = TrotPlanner(T_sw=T_sw, T_st=T_st, b=b, dir_leg=dir_leg)

        # --- rates -----------------------------------------------------------------------------------------------
        for name, value in (("physics_timestep", physics_timestep), ("pv_timestep", pv_timestep),
                            ("control_timestep", control_timestep), ("observation_period", observation_period)):
            _check_positive(name, value)
        self._substeps_per_tick = self._ratio("pv_timestep", pv_timestep, "physics_timestep", physics_timestep)
        self._ticks_per_step = self._ratio("control_timestep", control_timestep, "pv_timestep", pv_timestep)
        obs_substeps = self._ratio("observation_period", observation_period, "physics_timestep", physics_timestep)
        if obs_substeps % self._substeps_per_tick:
            raise ValueError(f"observation_period={observation_period} s must be a multiple of "
                             f"pv_timestep={pv_timestep} s so samples fall on control ticks")
        if self._ticks_per_step % 2:
            raise ValueError(f"control_timestep / pv_timestep = {self._ticks_per_step} must be even for "
                             "Simpson's 1/3 rule over the agent step")
        self.set_timesteps(control_timestep=control_timestep, physics_timestep=physics_timestep)
        self._pv_timestep = float(pv_timestep)
        option = self._arena.mjcf_model.option
        option.noslip_iterations = 0      # composer's default of 5 costs 20-45 % and the toes need none
        option.integrator = "implicitfast"  # implicit in joint damping / armature: stable at the stiff PV gains
        option.cone = "pyramidal"

        # --- PV gains and drivetrain vectors in actuator order --------------------------------------------------
        kp = np.broadcast_to(np.asarray(kp, float), (2,))
        kv = np.broadcast_to(np.asarray(kv, float), (2,))
        if not (np.all(np.isfinite(kp)) and np.all(kp > 0) and np.all(np.isfinite(kv)) and np.all(kv >= 0)):
            raise ValueError(f"PV gains kp={kp.tolist()} must be > 0 and kv={kv.tolist()} >= 0 (hip, knee)")
        per_type = lambda pair: np.array([pair[0] if jt == "hip" else pair[1] for jt in ACTUATOR_JOINT_TYPES])
        self._kp = per_type(kp)
        self._kv = per_type(kv)
        dt = self._robot.drivetrain
        self._ratio_n = dt.per_actuator("ratio", ACTUATOR_JOINT_TYPES)
        self._torque_limit = dt.per_actuator("torque_limit", ACTUATOR_JOINT_TYPES)
        self._neg_torque_limit = -self._torque_limit
        self._k_t = dt.per_actuator("torque_constant", ACTUATOR_JOINT_TYPES)
        self._resistance = dt.per_actuator("winding_resistance", ACTUATOR_JOINT_TYPES)

        # --- observables: the IMU with a `history`-frame buffer sampled every `observation_period` (eq. 11) -------
        if int(history) != history or history < 1:
            raise ValueError(f"history={history!r} must be a positive integer number of frames")
        self._history = int(history)
        for obs in self._robot.observables.imu:
            obs.configure(update_interval=obs_substeps, buffer_size=self._history, enabled=True)
        self._step_progress = observable.Generic(
            lambda physics: np.array([np.mod(physics.time(), self._planner.T_step) / self._planner.T_step]))
        self._step_progress.enabled = bool(step_progress)
        self._task_observables = {"step_progress": self._step_progress}

        self._action_lower = np.tile(ACTION_LOWER_PER_LEG, 4)
        self._action_upper = np.tile(ACTION_UPPER_PER_LEG, 4)
        n = self._ticks_per_step
        self._tau_log = np.zeros((n + 1, 8))
        self._qdot_log = np.zeros((n + 1, 8))
        self._q_des = np.zeros((n, 8))
        self._qdot_des = np.zeros((n, 8))
        self._tick = 0
        self._substep = 0
        self._tick_count = 0
        self._metrics = types.MappingProxyType({})
        self._action = self.nominal_action
        self._reward = 0.0
        self._fallen = False
        self._off_track = False
        self._reached_goal = False

    @staticmethod
    def _ratio(name_a, a, name_b, b) -> int:
        ratio = a / b
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"{name_a}={a} s must be a whole multiple of {name_b}={b} s")
        return int(round(ratio))

    # --- composer API -----------------------------------------------------------------------------------------------
    @property
    def root_entity(self):
        return self._arena

    @property
    def arena(self):
        return self._arena

    @property
    def robot(self) -> Laelaps:
        return self._robot

    @property
    def planner(self) -> TrotPlanner:
        return self._planner

    @property
    def task_observables(self):
        return self._task_observables

    @property
    def pv_timestep(self) -> float:
        """Planner / PV controller period [s] (500 Hz by default)."""
        return self._pv_timestep

    @property
    def substeps_per_tick(self) -> int:
        return self._substeps_per_tick

    @property
    def ticks_per_control_step(self) -> int:
        return self._ticks_per_step

    @property
    def time_limit(self) -> float:
        """Episode length [s]; the environment ends the episode (a truncation, discount 1) at this time."""
        return self._time_limit

    @property
    def energy_term(self) -> str:
        return self._energy_term

    @property
    def nominal_action(self) -> np.ndarray:
        """A constant trotting action: x0 = -0.04 m, y0 = -0.52 m, a = 0.06 m on every leg (V_st = 2a / T_st = 0.24 m/s)."""
        return np.tile(NOMINAL_LEG_ACTION, 4)

    @property
    def metrics(self):
        """Read-only mapping of this agent step's energies, distances and reward terms (see BUILD_NOTES.md)."""
        return self._metrics

    @property
    def last_action(self) -> np.ndarray:
        """The (clipped) action of the current agent step."""
        return self._action.copy()

    @property
    def last_step_samples(self):
        """The 500 Hz samples the last agent step integrated: (tau [N m], qdot [rad/s]), each (n_ticks + 1, 8)."""
        return self._tau_log.copy(), self._qdot_log.copy()

    def action_spec(self, physics):
        return specs.BoundedArray(shape=(12,), dtype=np.float64, minimum=self._action_lower,
                                  maximum=self._action_upper, name="\t".join(ACTION_NAMES))

    def get_reward_spec(self):
        return specs.Array(shape=(), dtype=np.float64, name="reward")

    def get_discount_spec(self):
        return specs.BoundedArray(shape=(), dtype=np.float64, minimum=0.0, maximum=1.0, name="discount")

    def after_compile(self, physics, random_state):
        joints = physics.bind(self._robot.actuated_joints)
        self._qpos_adr = np.array(joints.qposadr).ravel()
        self._dof_adr = np.array(joints.dofadr).ravel()
        self._act_idx = np.array(physics.bind(self._robot.actuators).element_id).ravel()
        # Cached views into MjData: valid until the next recompile, which calls this hook again.
        self._qpos = physics.data.qpos
        self._qvel = physics.data.qvel
        self._ctrl = physics.data.ctrl
        self._mass = self._robot.total_mass(physics)

    def initialize_episode(self, physics, random_state):
        planner_x, planner_y, _, _, _ = self._planner.toe_targets(0.0, *self.nominal_action.reshape(4, 3).T)
        q_hip, q_arm, _ = kinematics.inverse(planner_x, planner_y)
        self._robot.set_leg_pose(physics, q_hip, q_arm)
        surface = self._arena.surface_height
        height = surface - np.min(planner_y) + 0.002  # toes 2 mm above the ground
        yaw = random_state.uniform(-self._init_yaw_noise, self._init_yaw_noise) if self._init_yaw_noise else 0.0
        self._robot.set_pose(physics, position=[0.0, 0.0, height], quaternion=[np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
        self._robot.set_velocity(physics, velocity=np.zeros(3), angular_velocity=np.zeros(3))
        physics.bind(self._robot.mjcf_model.find_all("joint")).qvel = 0.0
        physics.bind(self._robot.actuators).ctrl = 0.0
        self._tick_count = 0
        self._episode_energy = {"total": 0.0, "mechanical": 0.0, "electrical": 0.0}
        self._x_start = None  # set after the arena hooks ran (belt reset): see `_position`
        self._reward = 0.0
        self._fallen = self._off_track = self._reached_goal = False
        self._tau_log[:] = 0.0
        self._qdot_log[:] = 0.0
        self._metrics = types.MappingProxyType(self._zero_metrics())

    @staticmethod
    def _zero_metrics():
        m = {k: 0.0 for k in METRIC_KEYS}
        m["cost_of_transport"] = float("nan")
        return m

    def _position(self, physics):
        """Trunk (x, y) [m] relative to the ground surface: on a Treadmill x adds the belt's travel."""
        xpos = physics.bind(self._robot.trunk).xpos
        return float(xpos[0] + self._arena.belt_travel(physics)), float(xpos[1])

    def validate_action(self, action) -> np.ndarray:
        """Checks shape and finiteness and clips to the action bounds (eq. 10 order)."""
        action = np.asarray(action, dtype=float)
        if action.shape != (12,):
            raise ValueError(f"action has shape {action.shape}; expected (12,): (x0, y0, a) for each of {LEGS}")
        bad = ~np.isfinite(action)
        if bad.any():
            entries = ", ".join(f"{ACTION_NAMES[i]}={action[i]}" for i in np.flatnonzero(bad))
            raise ValueError(f"action has non-finite entries: {entries}")
        return np.clip(action, self._action_lower, self._action_upper)

    def before_step(self, physics, action, random_state):
        action = self.validate_action(action)
        self._action = action
        if self._x_start is None:
            self._x_start, _ = self._position(physics)
        self._x_prev, self._y_prev = self._position(physics)
        x0, y0, a = action.reshape(4, 3).T
        # Joint targets for every tick of this step: the planner is open-loop in time and the action is constant.
        t = (self._tick_count + np.arange(self._ticks_per_step)) * self._pv_timestep
        tx, ty, txd, tyd, _ = self._planner.toe_targets(t, x0, y0, a)
        q_hip, q_arm, clipped = kinematics.inverse(tx, ty)
        # A projected target moves radially: drop the radial part of its velocity so it cannot fight the projection.
        if clipped.any():
            r = np.hypot(tx, ty)
            radial = (txd * tx + tyd * ty) / r**2
            txd = np.where(clipped, txd - radial * tx, txd)
            tyd = np.where(clipped, tyd - radial * ty, tyd)
        qd_hip, qd_arm = kinematics.joint_velocities(q_hip, q_arm, txd, tyd)
        self._q_des[:, 0::2], self._q_des[:, 1::2] = q_hip, q_arm
        self._qdot_des[:, 0::2], self._qdot_des[:, 1::2] = qd_hip, qd_arm
        self._ik_clipped = int(clipped.sum())
        self._tick = 0
        self._substep = 0

    def control_tick(self, physics):
        """One 500 Hz tick: PV control tau = Kp (q_des - q) + Kv (qdot_des - qdot), saturated, held for the tick."""
        k = self._tick
        q = self._qpos[self._qpos_adr]
        qd = self._qvel[self._dof_adr]
        tau = self._kp * (self._q_des[k] - q) + self._kv * (self._qdot_des[k] - qd)
        # np.maximum/np.minimum: np.clip costs several microseconds on 8-vectors, 250 times per step.
        np.minimum(np.maximum(tau, self._neg_torque_limit, out=tau), self._torque_limit, out=tau)
        self._ctrl[self._act_idx] = tau
        self._tau_log[k] = tau
        self._qdot_log[k] = qd
        self._tick = k + 1

    def before_substep(self, physics, action, random_state):
        # Used by the per-substep (stock composer) path only; the fast path calls `control_tick` itself.
        if self._substep % self._substeps_per_tick == 0:
            self.control_tick(physics)
        self._substep += 1

    def after_step(self, physics, random_state):
        n = self._ticks_per_step
        if self._tick != n:
            raise RuntimeError(f"agent step ran {self._tick} control ticks, expected {n}")
        self._tick_count += n
        # End sample: the torque held over the last tick, at the final velocity (zero-order hold).
        self._tau_log[n] = self._tau_log[n - 1]
        self._qdot_log[n] = self._qvel[self._dof_adr]
        e_act, e_el = energy.step_energies(self._tau_log, self._qdot_log, self._pv_timestep, self._ratio_n,
                                           self._k_t, self._resistance)
        e_tot = e_act + e_el
        ep = self._episode_energy
        ep["mechanical"] += e_act
        ep["electrical"] += e_el
        ep["total"] += e_tot
        qdd = np.diff(self._qdot_log, axis=0) / self._pv_timestep
        accel_integral = float(np.sum(qdd**2) * self._pv_timestep)

        x, y = self._position(physics)
        dx_ep = x - self._x_start
        reward_x = self._w_x * abs(x - self._x_prev)
        reward_y = -self._w_y * (abs(y) - abs(self._y_prev))
        if self._energy_term == "total":
            reward_en = -self._w_en * e_tot / (max(dx_ep, 0.0) + self._eps)
        elif self._energy_term == "mechanical":
            reward_en = -self._w_en * e_act / (max(dx_ep, 0.0) + self._eps)
        elif self._energy_term == "joint_accel":
            reward_en = -self._w_acc * accel_integral
        else:
            reward_en = 0.0
        self._reward = reward_x + reward_y + reward_en

        trunk_xpos = physics.bind(self._robot.trunk).xpos
        roll, pitch, _ = quat_to_rpy(physics.bind(self._robot.imu_sensors["orientation"]).sensordata)
        surface = self._arena.surface_height
        self._fallen = bool(trunk_xpos[2] - surface < self._fall_height or abs(roll) > self._fall_angle
                            or abs(pitch) > self._fall_angle)
        self._off_track = not self._arena.robot_on_track(physics, trunk_xpos[:2])
        self._reached_goal = bool(dx_ep >= self._goal_distance)
        self._metrics = types.MappingProxyType({
            "energy_mechanical": e_act, "energy_electrical": e_el, "energy_total": e_tot,
            "episode_energy_total": ep["total"], "episode_energy_mechanical": ep["mechanical"],
            "episode_energy_electrical": ep["electrical"], "episode_distance": dx_ep,
            "cost_of_transport": energy.cost_of_transport(ep["total"], self._mass, dx_ep),
            "reward_x": reward_x, "reward_y": reward_y, "reward_energy": reward_en, "reward": self._reward,
            "ik_clipped": float(self._ik_clipped), "joint_accel_integral": accel_integral, "lateral_position": y,
            "speed": (x - self._x_prev) / self.control_timestep, "fallen": float(self._fallen or self._off_track),
            "success": float(self._reached_goal),
        })

    def get_reward(self, physics):
        return self._reward

    def get_discount(self, physics):
        # A fall (or leaving the belt) is a failure: discount 0 so that TorchRL sees `terminated`. The goal and the
        # time limit end the episode with discount 1 (no penalty for reaching the goal).
        return 0.0 if (self._fallen or self._off_track) else 1.0

    def should_terminate_episode(self, physics):
        return self._fallen or self._off_track or self._reached_goal
