"""The trotting Task: composer hooks, observables, termination and metrics around the controller, meter and reward.

The control stack of the paper's Fig. 4:
  * physics at 5 kHz (`TaskConfig.physics_timestep` = 0.2 ms, from assets/scene.xml);
  * the half-ellipse planner (eqs. 3-5), inverse kinematics and the PV joint controllers at 500 Hz
    (`pv_timestep` = 2 ms, every 10 physics steps, the torque held in between): `controller.TrotController`;
  * the agent at 2 Hz (`control_timestep` = 0.5 s): one action (eq. 10) at every touchdown / liftoff.
One agent step as data: `before_step` validates the action and plans the joint targets of its 250 ticks;
`control_tick` (each tick) applies the PV torque and hands the sample to the `energy.EnergyMeter`; `after_step`
closes the meter (eq. 6), builds the `rewards.StepRecord`, calls the task's reward function (eqs. 7-9 or a
variant), judges termination and writes the metrics (`laelaps_dmc.env.metrics`).
"""

from __future__ import annotations

import types
from typing import Optional

import mujoco
import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable
from dm_env import specs

from laelaps_dmc.control import energy as energy_lib
from laelaps_dmc.env import metrics as metrics_lib
from laelaps_dmc.env import privileged, pushes, rewards, scene
from laelaps_dmc.env.arenas import Floor, TrottingArena
from laelaps_dmc.env.config import IMU_NOISE, TaskConfig
from laelaps_dmc.control.controller import (ACTION_LOWER, ACTION_UPPER, GAIN_LOWER, GAIN_NAMES, GAIN_UPPER,
                                            SWING_GAIN_NAMES,
                                    NOMINAL_LEG_ACTION, TrotController, expand_groups, group_layout, leg_groups,
                                    per_actuator, reduce_to_groups, validate_action)
from laelaps_dmc.control.energy import EnergyMeter
from laelaps_dmc.env.robot import ACTUATOR_JOINT_TYPES, Laelaps, quat_to_rpy


#: The gains a task with `gains_in_action` reports, in its action's order (`controller.GAIN_NAMES`); defined in the
#: metric schema.
GAIN_METRICS = metrics_lib.GAIN_METRICS


class Trot(composer.Task):
    """Trot forward to a goal `config.goal_distance` ahead, rewarded by `rewards.REWARDS[config.reward]`.

    x is along the goal direction (+x), y lateral, both of the trunk, measured relative to the ground surface
    (the arena's `progress_offset`, e.g. a treadmill belt's travel).

    Args:
      config: the task's settings (`TaskConfig`; default: the paper's trot_energy).
      arena: a `TrottingArena` (default: `Floor()`).
      robot: a `Laelaps` (default: `Laelaps()`).
    """

    def __init__(self, config: Optional[TaskConfig] = None, arena: Optional[TrottingArena] = None,
                 robot: Optional[Laelaps] = None):
        self._config = config if config is not None else TaskConfig()
        self._reward_fn = rewards.get(self._config.reward)
        channels = rewards.channels(self._config.reward, self._config.weights)
        gains = GAIN_METRICS if self._config.gains_in_action else ()
        self._metric_keys = metrics_lib.task_metric_keys(channels) + tuple(
            m.name for m in self.extra_metrics + gains)
        self._arena = arena if arena is not None else Floor()
        self._robot = robot if robot is not None else Laelaps()
        self._arena.add_free_entity(self._robot)
        scene.apply_options(self._arena.mjcf_model, timestep=self._config.physics_timestep)
        self.set_timesteps(control_timestep=self._config.control_timestep,
                           physics_timestep=self._config.physics_timestep)
        drivetrain = self._robot.drivetrain
        per_actuator = lambda field: drivetrain.per_actuator(field, ACTUATOR_JOINT_TYPES)
        cfg = self._config
        self._controller = TrotController(cfg.gait, cfg.kp, cfg.kv, per_actuator("torque_limit"), cfg.pv_timestep,
                                          cfg.ticks_per_step, blend_ticks=cfg.blend_ticks)
        self._groups = leg_groups(cfg.leg_groups)
        self._drivetrain_arrays = {k: per_actuator(k) for k in ("ratio", "torque_constant", "winding_resistance")}
        self._meter = self._make_meter(np.ones(8), np.ones(8))
        self._gain_factors = (np.ones(8), np.ones(8))  # domain randomisation's, per actuator
        self._perturbation_rng = np.random.default_rng(cfg.init_perturbation_seed)
        self._build_observables()
        self._metrics = types.MappingProxyType({})
        self._action = self.full_nominal_action
        self._previous_agent_action, self._action_change_sq = None, 0.0  # `w_action_rate`'s memory
        self._reward = 0.0
        self._failed = self._reached_goal = self._limit_ended = False

    def _make_meter(self, torque_constant_factors, resistance_factors) -> EnergyMeter:
        cfg, arrays = self._config, self._drivetrain_arrays
        return EnergyMeter(cfg.ticks_per_step, cfg.pv_timestep, arrays["ratio"],
                           arrays["torque_constant"] * torque_constant_factors,
                           arrays["winding_resistance"] * resistance_factors)

    def _build_observables(self):
        """The IMU with a `history`-frame buffer sampled every `observation_period` (eq. 11), and the gait phase."""
        cfg = self._config
        for name, obs in zip(IMU_NOISE, self._robot.observables.imu):
            obs.configure(update_interval=cfg.observation_substeps, buffer_size=cfg.history, enabled=True)
            if cfg.imu_noise:  # composer's corruptor, on every sample; its own stream (see initialize_episode)
                half = cfg.imu_noise * IMU_NOISE[name]
                obs.corruptor = lambda v, random_state, h=half: v + self._noise_rng.uniform(-h, h, np.shape(v))
        self._noise_rng = np.random.RandomState(0)
        period = cfg.gait.T_step
        step_progress = observable.Generic(lambda physics: np.array([np.mod(physics.time(), period) / period]))
        step_progress.enabled = bool(cfg.step_progress)
        self._observed_action = np.zeros(self.action_layout[0].shape)  # `observe_last_action`'s, in [-1, 1]
        last_action = observable.Generic(lambda physics: self._observed_action.copy())
        # Sampled with the IMU, not every substep: it changes only at a step's start.
        last_action.configure(update_interval=cfg.observation_substeps, enabled=bool(cfg.observe_last_action))
        self._task_observables = {"step_progress": step_progress, "last_action": last_action}
        if cfg.privileged_state:  # for the critic only; sampled with the IMU, latest sample
            state = observable.Generic(lambda physics: privileged.privileged_state(self, physics))
            state.configure(update_interval=cfg.observation_substeps, enabled=True)
            self._task_observables[privileged.KEY] = state

    # --- properties -------------------------------------------------------------------------------------------------
    @property
    def config(self) -> TaskConfig:
        return self._config

    @property
    def root_entity(self):
        return self._arena

    @property
    def arena(self) -> TrottingArena:
        return self._arena

    @property
    def robot(self) -> Laelaps:
        return self._robot

    @property
    def controller(self) -> TrotController:
        return self._controller

    @property
    def planner(self):
        return self._config.gait

    @property
    def meter(self) -> EnergyMeter:
        return self._meter

    @property
    def task_observables(self):
        return self._task_observables

    @property
    def steady_limit_ticks(self) -> int:
        """PV ticks so far this episode, from `config.steady_tick` on, with a motor at its torque limit (the count
        behind `torque_limit_share`)."""
        return self._limit_ticks

    @property
    def pv_timestep(self) -> float:
        """Planner / PV controller period [s] (500 Hz by default)."""
        return self._config.pv_timestep

    @property
    def substeps_per_tick(self) -> int:
        return self._config.substeps_per_tick

    @property
    def ticks_per_control_step(self) -> int:
        return self._config.ticks_per_step

    @property
    def time_limit(self) -> float:
        """Episode length [s]; the environment ends the episode (a truncation, discount 1) at this time."""
        return self._config.time_limit

    @property
    def reward_name(self) -> str:
        return self._config.reward

    @property
    def metric_keys(self) -> tuple:
        """Keys of `metrics`, the same after a reset and after every agent step (consumers build specs from them)."""
        return self._metric_keys

    @property
    def nominal_action(self) -> np.ndarray:
        """A constant trotting action in the task's action layout (`full_nominal_action`, one triple per leg
        group)."""
        full = self.full_nominal_action
        return np.concatenate([reduce_to_groups(full[:12], self._groups), full[12:]])

    @property
    def full_nominal_action(self) -> np.ndarray:
        """The nominal action with one (x0, y0, a) per leg: `controller.NOMINAL_LEG_ACTION` [m] on every leg; with
        `gains_in_action` the configured gains (`config.kp`, `config.kv`) follow, clipped to their box (twice with
        `phase_gains`, the swing's within `swing_gain_upper`)."""
        gait = np.tile(NOMINAL_LEG_ACTION, 4)
        if not self.gains_in_action:
            return gait
        gains = np.clip(self._configured_gains, GAIN_LOWER, self.gain_upper)
        if not self._config.phase_gains:
            return np.concatenate([gait, gains])
        return np.concatenate([gait, gains, np.clip(self._configured_gains, GAIN_LOWER, self.swing_gain_upper)])

    @property
    def _configured_gains(self) -> np.ndarray:
        """`config.kp`, `config.kv` in the action's order (`controller.GAIN_NAMES`): hip Kp, hip Kv, knee Kp, knee Kv."""
        (kp_hip, kp_knee), (kv_hip, kv_knee) = self._config.kp, self._config.kv
        return np.array([kp_hip, kv_hip, kp_knee, kv_knee], dtype=np.float64)

    @property
    def action_layout(self):
        """(lower, upper, names) of the agent's action: one (x0, y0, a) per leg group (`config.leg_groups`; eq. 10's
        12 numbers by default); with `gains_in_action` the 4 gains follow within `controller.GAIN_LOWER` and
        `gain_upper` (and with `phase_gains` the swing phase's 4, within `swing_gain_upper`)."""
        lower, upper, names = group_layout(self._groups)
        if not self.gains_in_action:
            return lower, upper, names
        if not self._config.phase_gains:
            return np.concatenate([lower, GAIN_LOWER]), np.concatenate([upper, self.gain_upper]), names + GAIN_NAMES
        return (np.concatenate([lower, GAIN_LOWER, GAIN_LOWER]),
                np.concatenate([upper, self.gain_upper, self.swing_gain_upper]),
                names + GAIN_NAMES + SWING_GAIN_NAMES)

    @property
    def gains_in_action(self) -> bool:
        """Whether the action carries the PV gains (`config.gains_in_action`; the `*_gains` tasks)."""
        return self._config.gains_in_action

    @property
    def gain_upper(self) -> np.ndarray:
        """The action's gains' upper edges: `config.gain_upper`, or `controller.GAIN_UPPER` without it."""
        return GAIN_UPPER if self._config.gain_upper is None else np.asarray(self._config.gain_upper)

    @property
    def swing_gain_upper(self) -> np.ndarray:
        """The swing set's upper edges with `phase_gains`: `config.swing_gain_upper`, else `gain_upper`."""
        return self.gain_upper if self._config.swing_gain_upper is None else np.asarray(self._config.swing_gain_upper)

    @property
    def metrics(self):
        """Read-only mapping of the episode's and the last agent step's numbers (`laelaps_dmc.env.metrics`)."""
        return self._metrics

    #: Task-specific metrics beyond the schema (`metrics_lib.Metric`s), after the reward channels in `metrics`;
    #: with `gains_in_action`, `GAIN_METRICS` follow them.
    extra_metrics = ()

    @property
    def last_action(self) -> np.ndarray:
        """The (clipped) action of the current agent step, one (x0, y0, a) per leg (a grouped action expanded)."""
        return self._action.copy()

    @property
    def last_step_samples(self):
        """The 500 Hz samples the last agent step integrated: (tau [N m], qdot [rad/s]), each (n_ticks + 1, 8)."""
        return self._meter.tau.copy(), self._meter.qdot.copy()

    @property
    def tick_targets(self):
        """The joint targets of the control tick that ran last: (q_des [rad], qdot_des [rad/s]), each (8,) in actuator
        order. For tick observers (`LaelapsEnvironment.add_tick_callback`)."""
        k = self._last_tick()
        return self._targets.q_des[k].copy(), self._targets.qdot_des[k].copy()

    @property
    def tick_gains(self):
        """The PV gains of the control tick that ran last: (kp [N m/rad], kv [N m s/rad]), each (8,) in actuator
        order; they differ from `controller.kp` / `kv` while a new action takes over (`config.action_blend`)."""
        targets, k = self._targets, self._last_tick()
        if targets.kp is None:
            return self._controller.kp.copy(), self._controller.kv.copy()
        return targets.kp[k].copy(), targets.kv[k].copy()

    def _last_tick(self) -> int:
        """Index in the step of the control tick that ran last (for the tick observers' properties)."""
        if getattr(self, "_targets", None) is None or self._tick == 0:
            raise RuntimeError("no control tick has run in this agent step yet")
        return self._tick - 1

    def action_spec(self, physics):
        lower, upper, names = self.action_layout
        return specs.BoundedArray(shape=lower.shape, dtype=np.float64, minimum=lower, maximum=upper,
                                  name="\t".join(names))

    def get_reward_spec(self):
        return specs.Array(shape=(), dtype=np.float64, name="reward")

    def get_discount_spec(self):
        return specs.BoundedArray(shape=(), dtype=np.float64, minimum=0.0, maximum=1.0, name="discount")

    # --- episode ----------------------------------------------------------------------------------------------------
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
        robot_joints = self._robot.mjcf_model.find_all("joint")
        self._home_joints = robot_joints
        self._home_qpos = scene.home_qpos_for([j.name for j in robot_joints])
        # The compiled values that domain randomisation scales.
        self._bodies = self._robot.mjcf_model.find_all("body")
        self._nominal_mass = np.array(physics.bind(self._bodies).mass, copy=True)
        self._nominal_inertia = np.array(physics.bind(self._bodies).inertia, copy=True)
        self._nominal_friction = np.array(physics.bind(self._arena.ground_geoms).friction, copy=True)
        self._trunk_id = int(physics.bind(self._robot.trunk).element_id)
        self._xfrc = physics.data.xfrc_applied

    def _randomize(self, physics, random_state):
        """This episode's draw of masses, ground friction, K_T, R and PV gains (`laelaps_dmc.env.randomization`)."""
        draw = self._config.randomization.draw(random_state, len(self._bodies), len(self._act_idx))
        bodies = physics.bind(self._bodies)
        bodies.mass = self._nominal_mass * draw.mass
        bodies.inertia = self._nominal_inertia * draw.mass[:, None]
        friction = self._nominal_friction.copy()
        friction[:, 0] *= draw.friction
        physics.bind(self._arena.ground_geoms).friction = friction
        # Constants derived from masses (subtree masses, the solver's inverse weights) follow the new masses.
        mujoco.mj_setConst(physics.model.ptr, physics.data.ptr)
        self._mass = self._robot.total_mass(physics)
        self._meter = self._make_meter(draw.torque_constant, draw.resistance)
        self._gain_factors = (draw.kp, draw.kv)
        self._set_gains(self._config.kp, self._config.kv)
        self._draw = draw

    @property
    def randomization_draw(self):
        """The factors of this episode's domain randomisation (`randomization.Draw`), or None when it is off."""
        return getattr(self, "_draw", None)

    def _set_gains(self, kp, kv, kp_swing=None, kv_swing=None):
        """Sets the controller's PV gains to (hip, knee) `kp`, `kv` (and the swing phase's `kp_swing`, `kv_swing`,
        where given) times this episode's randomisation factors."""
        fp, fv = self._gain_factors
        swing = (None, None) if kp_swing is None else (per_actuator(kp_swing) * fp, per_actuator(kv_swing) * fv)
        self._controller.set_gains(per_actuator(kp) * fp, per_actuator(kv) * fv, *swing)

    def initialize_episode(self, physics, random_state):
        self._arena.initialize_ground(physics, random_state)  # this episode's terrain, before the robot stands on it
        if self._config.randomization.enabled:  # off: no draw, so the random sequence is the unrandomised one
            self._randomize(physics, random_state)
        if self.gains_in_action:  # each episode starts at the configured gains, whatever the last one's action set
            self._commanded = self._configured_gains
            self._set_gains(self._config.kp, self._config.kv)
        physics.bind(self._home_joints).qpos = self._home_qpos
        height = self._arena.ground_height(0.0, 0.0) + scene.home_height()
        noise = self._config.init_yaw_noise
        yaw = random_state.uniform(-noise, noise) if noise else 0.0
        if self._config.init_perturbation:  # its own stream: the episode's random sequence stays the unperturbed one
            dz, dyaw = self._perturbation_rng.normal(0.0, self._config.init_perturbation, size=2)
            height, yaw = height + dz, yaw + dyaw
        position, quaternion = [0.0, 0.0, height], [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        theta = self._arena.inclination
        if theta:  # on an incline: the home stance pitched with the surface, home_height along its normal
            position = [-scene.home_height() * np.sin(theta), 0.0,
                        self._arena.ground_height(0.0, 0.0) + scene.home_height() * np.cos(theta)]
            pitch = np.array([np.cos(-theta / 2), 0.0, np.sin(-theta / 2), 0.0])  # -theta about y: nose up hill
            pitched = np.empty(4)
            mujoco.mju_mulQuat(pitched, pitch, np.asarray(quaternion, float))  # yaw first, then the pitch
            quaternion = pitched
        # Last of the episode's draws, so a seed's start, goal and randomisation do not depend on the pushes.
        self._pushes = pushes.PushSchedule.draw(random_state, self._config.push, self._config.push_interval,
                                                self._config.push_duration, self._config.time_limit) \
            if self._config.push else None
        self._xfrc[self._trunk_id] = 0.0
        if self._config.imu_noise:  # seeded by the episode, drawn apart from it: noise leaves the physics alone
            self._noise_rng = np.random.RandomState(random_state.randint(2**31))
        self._robot.set_pose(physics, position=position, quaternion=quaternion)
        self._robot.set_velocity(physics, velocity=np.zeros(3), angular_velocity=np.zeros(3))
        physics.bind(self._home_joints).qvel = 0.0
        physics.bind(self._robot.actuators).ctrl = 0.0
        self._tick_count = 0
        self._limit_ticks = 0  # ticks after the first gait cycle with a torque at its limit (`torque_limit_share`)
        self._controller.reset()  # the first action acts at once (no last action to take over from)
        self._meter.reset()
        self._x_start = None  # set after the arena hooks ran (belt reset): see `_position`
        self._previous_agent_action = None  # the first step's action changes nothing (`w_action_rate`)
        self._observed_action = np.zeros_like(self._observed_action)  # no action yet (`observe_last_action`)
        self._max_abs_yaw = abs(yaw)
        self._reward = 0.0
        self._failed = self._reached_goal = self._limit_ended = False
        self._metrics = types.MappingProxyType(self._zero_metrics(physics))

    def _zero_metrics(self, physics):
        m = {k: 0.0 for k in self._metric_keys}
        m["cost_of_transport"] = metrics_lib.COT_UNDEFINED
        m["max_abs_yaw"] = self._max_abs_yaw
        m["lateral_position"] = float(physics.bind(self._robot.trunk).xpos[1])
        m.update(self._extra_metric_values(physics, None))
        return m

    def _extra_metric_values(self, physics, step: Optional[rewards.StepRecord]) -> dict:
        """Values of `extra_metrics` (a subclass adds its own to these): after a reset (`step` None) and after every
        agent step. With `gains_in_action`, `GAIN_METRICS`: the commanded gains (the stance set with `phase_gains`;
        domain randomisation, when on, scales them per actuator)."""
        if not self.gains_in_action:
            return {}
        return {m.name: float(g) for m, g in zip(GAIN_METRICS, self._commanded)}

    def _position(self, physics):
        """Trunk (progress, lateral) [m] relative to the ground surface (`TrottingArena.track_position`: x plus a
        belt's travel; the distance along an incline)."""
        return self._arena.track_position(physics, physics.bind(self._robot.trunk).xpos)

    def validate_action(self, action) -> np.ndarray:
        """Checks shape and finiteness, clips to the action bounds, and expands a grouped gait to eq. (10)'s one
        (x0, y0, a) per leg (what follows the gait, e.g. the gains of `gains_in_action`, is kept)."""
        action = validate_action(action, *self.action_layout)
        n = 3 * len(self._groups)
        return np.concatenate([expand_groups(action[:n], self._groups), action[n:]])

    # --- one agent step ---------------------------------------------------------------------------------------------
    def before_step(self, physics, action, random_state):
        self._action = self.validate_action(action)
        if self._config.weights.w_action_rate > 0 or self._config.observe_last_action:
            lower, upper, _ = self.action_layout  # the agent's action as it acted: clipped, in its own layout
            agent_action = np.clip(np.asarray(action, np.float64).reshape(lower.shape), lower, upper)
            self._action_change_sq = self._measure_action_change(agent_action)
            if self._config.observe_last_action:
                self._observed_action = 2.0 * (agent_action - 0.5 * (lower + upper)) / (upper - lower)
        if self._x_start is None:
            self._x_start, _ = self._position(physics)
            self._z_start = float(physics.bind(self._robot.trunk).xpos[2])
        self._x_prev, self._y_prev = self._position(physics)
        self._apply_action_gains()
        self._targets = self._controller.plan(self._tick_count, self._action[:12])
        self._tick = 0
        self._substep = 0

    def _measure_action_change(self, agent_action) -> float:
        """sum_j ((a_j - a_prev,j) / (upper_j - lower_j))^2 of the agent's (clipped, grouped) action against the
        previous step's (`rewards.StepRecord.action_change_sq`); 0 on an episode's first step and without a weight."""
        if not self._config.weights.w_action_rate > 0:
            return 0.0
        lower, upper, _ = self.action_layout
        previous, self._previous_agent_action = self._previous_agent_action, agent_action
        if previous is None:
            return 0.0
        return float(np.sum(((agent_action - previous) / (upper - lower)) ** 2))

    def _apply_action_gains(self) -> None:
        """With `gains_in_action`: sets the PV gains the step's action carries, before it is planned. They act from
        the step's first control tick to its last (or take over along `config.action_blend`, with the toe targets);
        with `phase_gains` the first set acts on a leg in stance (eq. 5), the second on a leg in swing (eq. 4)."""
        if not self.gains_in_action:
            return
        self._commanded = self._action[12:16].copy()
        kp_hip, kv_hip, kp_knee, kv_knee = self._commanded
        if self._config.phase_gains:
            skp_hip, skv_hip, skp_knee, skv_knee = self._action[16:20]
            self._set_gains((kp_hip, kp_knee), (kv_hip, kv_knee), (skp_hip, skp_knee), (skv_hip, skv_knee))
        else:
            self._set_gains((kp_hip, kp_knee), (kv_hip, kv_knee))

    def control_tick(self, physics):
        """One 500 Hz tick: the arena's tick hook, then the PV torque, held for the tick and sampled by the meter."""
        self._arena.control_tick(physics)
        k = self._tick
        if self._pushes is not None:  # held for the tick, like the torques
            self._xfrc[self._trunk_id, 1] = self._pushes.force_at((self._tick_count + k) * self._config.pv_timestep)
        qd = self._qvel[self._dof_adr]
        tau = self._controller.torque(self._targets, k, self._qpos[self._qpos_adr], qd)
        self._ctrl[self._act_idx] = tau
        self._meter.record(k, tau, qd)
        self._tick = k + 1

    def before_substep(self, physics, action, random_state):
        # Used by the per-substep (stock composer) path only; the fast path calls `control_tick` itself.
        if self._substep % self._config.substeps_per_tick == 0:
            self.control_tick(physics)
        self._substep += 1

    def after_step(self, physics, random_state):
        n = self._config.ticks_per_step
        if self._tick != n:
            raise RuntimeError(f"agent step ran {self._tick} control ticks, expected {n}")
        limit_ticks = self._steady_limit_ticks()
        self._limit_ticks += limit_ticks
        p = self._config.torque_limit_termination
        # CaT: a step at a torque limit ends the episode with probability p (drawn only when on, so that p = 0 leaves
        # the episode's random stream as it was).
        self._limit_ended = bool(p > 0 and limit_ticks > 0 and random_state.uniform() < p)
        self._tick_count += n
        energy = self._meter.finish_step(self._qvel[self._dof_adr])
        x, y = self._position(physics)
        self._failed = self._judge_failure(physics)
        dx_ep = x - self._x_start
        self._reached_goal = bool(dx_ep >= self._config.goal_distance)
        step = rewards.StepRecord(e_act=energy.mechanical, e_el=energy.electrical,
                                  joint_accel_integral=energy.joint_accel_integral, dx=x - self._x_prev,
                                  abs_y_prev=abs(self._y_prev), abs_y_now=abs(y), dx_ep=dx_ep, failed=self._failed,
                                  weight=self._mass * energy_lib.GRAVITY,
                                  torque_excess_integral=self._torque_excess_integral(),
                                  action_change_sq=self._action_change_sq, duration=self._config.control_timestep,
                                  limit_ticks=limit_ticks)
        self._reward, channels = self._reward_fn(step, self._config.weights)
        self._metrics = types.MappingProxyType(self._step_metrics(physics, step, energy, channels, y))

    def _torque_excess_integral(self) -> float:
        """int sum_i max(|tau_i| - soft_torque_limit tau_max,i, 0) dt over the step's ticks [N m s] (each tick's
        torque is held for pv_timestep); 0 without a torque-limit weight, where nothing prices it."""
        w = self._config.weights
        if not w.w_torque_limit > 0:
            return 0.0
        tau = self._meter.tau[:self._config.ticks_per_step]  # the last row repeats the last tick (the meter's hold)
        excess = np.abs(tau) - w.soft_torque_limit * self._controller.torque_limit
        return float(np.maximum(excess, 0.0).sum() * self._config.pv_timestep)

    def _steady_limit_ticks(self) -> int:
        """Ticks of this step from `config.steady_tick` on at which an actuated joint's PV torque is at its limit (the
        law clips there, so |tau| = tau_max to rounding)."""
        n = self._config.ticks_per_step
        skip = min(max(self._config.steady_tick - self._tick_count, 0), n)
        at_limit = np.abs(self._meter.tau[skip:n]) >= self._controller.torque_limit - 1e-9
        return int(at_limit.any(axis=1).sum())

    def _torque_limit_share(self) -> float:
        """`torque_limit_share`: the limit ticks over the ticks after the first gait cycle so far (0 before any)."""
        steady = self._tick_count - self._config.steady_tick
        return self._limit_ticks / steady if steady > 0 else 0.0

    def _judge_failure(self, physics) -> bool:
        """A fall (trunk low above the local ground, or tilted) or leaving the track."""
        trunk_xpos = physics.bind(self._robot.trunk).xpos
        roll, pitch, yaw = quat_to_rpy(physics.bind(self._robot.imu_sensors["orientation"]).sensordata)
        self._max_abs_yaw = max(self._max_abs_yaw, abs(float(yaw)))
        ground = self._arena.ground_height(trunk_xpos[0], trunk_xpos[1])
        angle = self._config.fall_angle
        pitch = pitch + self._arena.inclination  # relative to the surface (nose up an incline is pitch -theta)
        fallen = trunk_xpos[2] - ground < self._config.fall_height or abs(roll) > angle or abs(pitch) > angle
        return bool(fallen or not self._arena.on_track(physics, trunk_xpos[:2]))

    def _step_metrics(self, physics, step: rewards.StepRecord, energy, channels, y) -> dict:
        meter = self._meter
        elapsed = self._tick_count * self._config.pv_timestep
        out = {
            "distance": step.dx_ep, "energy_total": meter.episode_total,
            "energy_mechanical": meter.episode_mechanical, "energy_electrical": meter.episode_electrical,
            "cost_of_transport": meter.cost_of_transport(self._mass, step.dx_ep),
            "speed": step.dx_ep / elapsed, "max_abs_yaw": self._max_abs_yaw, "lateral_position": y,
            "success": float(self._reached_goal), "fallen": float(self._failed),
            "torque_limit_share": self._torque_limit_share(),
            "step_energy_total": energy.total, "step_energy_mechanical": energy.mechanical,
            "step_energy_electrical": energy.electrical, "step_joint_accel_integral": energy.joint_accel_integral,
            "step_ik_clipped": float(self._targets.ik_clipped), "step_speed": step.dx / self.control_timestep,
            "reward": self._reward,
        }
        out.update({metrics_lib.REWARD_CHANNEL_PREFIX + k: v for k, v in channels.items()})
        out.update(self._extra_metric_values(physics, step))
        return out

    def get_reward(self, physics):
        return self._reward

    def get_discount(self, physics):
        # A fall (or leaving the belt) is a failure: discount 0 so that TorchRL sees `terminated`. The goal and the
        # time limit end the episode with discount 1 (no penalty for reaching the goal). So does a step ended by
        # `torque_limit_termination`: a constraint as a termination, the future return lost.
        return 0.0 if self._failed or self._limit_ended else 1.0

    def should_terminate_episode(self, physics):
        return self._failed or self._reached_goal or self._limit_ended


#: What `SlopeTrot` adds (defined in the metric schema): the climb's potential energy, and the CoT without it.
SLOPE_METRICS = metrics_lib.SLOPE_METRICS


class SlopeTrot(Trot):
    """`Trot` on an incline (`arenas.Slope`): progress and CoT along the slope, plus `SLOPE_METRICS`.

    The CoT is the paper's, E_tot / (m g distance) with the distance along the incline. Uphill part of E_tot is
    stored as potential energy m g height_gain; `cost_of_transport_net` takes it out (downhill it adds the released
    energy, which the actuators absorb: eq. (6) counts braking power |P| too, and nothing is regenerated).
    """

    extra_metrics = SLOPE_METRICS

    @property
    def full_nominal_action(self) -> np.ndarray:
        """The level-ground nominal gait with every ellipse centre moved by -h tan(theta) along the trunk's x
        (h: the home trunk height), clipped to the eq. (10) bounds: the trunk's weight then falls where it falls on
        level ground relative to the feet. Without the shift the level nominal tips over forward within 3-6 s at
        -5 to -7 deg (BUILD_NOTES.md, "Beyond the paper")."""
        action = super().full_nominal_action  # (with gains_in_action the gains follow the gait, unshifted)
        gait = action[:12].reshape(4, 3)
        gait[:, 0] -= scene.home_height() * np.tan(self._arena.inclination)
        return np.concatenate([np.clip(gait.ravel(), ACTION_LOWER, ACTION_UPPER), action[12:]])

    def _extra_metric_values(self, physics, step):
        out = super()._extra_metric_values(physics, step)
        if step is None:
            return {**out, "height_gain": 0.0, "cost_of_transport_net": metrics_lib.COT_UNDEFINED}
        gain = float(physics.bind(self._robot.trunk).xpos[2]) - self._z_start
        stored = self._mass * energy_lib.GRAVITY * gain  # m g dh [J]
        return {**out, "height_gain": gain,
                "cost_of_transport_net": energy_lib.cost_of_transport(self._meter.episode_total - stored,
                                                                      self._mass, step.dx_ep)}
