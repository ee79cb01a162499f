"""A batched MJX backend: N Laelaps II robots stepped together in JAX (issue 15).

The same agent step as the MuJoCo path (`docs/architecture.md`, "One agent step as data"), written in JAX so that
one `jax.jit`-compiled program advances a whole batch:

    action (12,) [m] -> clipped to the eq. (10) box
      -> `plan`: planner eqs. (3)-(5), IK with the workspace projection, joint-velocity targets (250 ticks x 8)
      -> `jax.lax.scan` over the 250 ticks: the PV law with its saturation (`pv_torque`), ctrl, 10 x `mjx.step`,
         the energy sample (tau, qdot at the tick's start) and the IMU sample (every `observation_period`)
      -> `step_energies`: Simpson's rule over the 251 samples, eq. (6), the joint-acceleration integral
      -> `StepRecord` -> the reward variants of `laelaps_dmc.env.rewards` (`JAX_REWARDS`, one per registry entry)
      -> termination (fall, goal, time limit), the task metrics (`laelaps_dmc.env.metrics`), the eq. (11) history.

The model is `assets/scene.xml` (robot + floor, the one copy of the solver options) with the suite's drivetrain,
ankle preload and total mass applied the way `robot.Laelaps` applies them (`build_model`); a test compares its
compiled arrays with the composer model's. Only the level-ground tasks with the eq. (10) action are supported
(`SUPPORTED_TASKS`: the paper's four); domain randomisation and `step_progress` are refused.

The compiled agent step does not depend on the reward variant, weights, gains or limits: they are data
(`Params`), so one compilation serves every task (`_batched_step` is jitted once per batch size and precision).

Precision: MJX follows JAX's default dtype. With `jax_enable_x64` (`float64=True`) the MJX physics matches C MuJoCo
to ~1e-8 over 500 steps; in float32 the Newton solver cannot reach the scene's tolerance 1e-8 and runs all 100
iterations, and qvel differs by ~1e-3 after 500 steps (BUILD_NOTES.md, "MJX backend").
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import Any, Dict, NamedTuple, Optional, Tuple

import mujoco
import numpy as np

try:
    import jax
    import jax.numpy as jnp
    from mujoco import mjx as _mjx
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("laelaps_dmc.mjx.backend needs jax and mujoco-mjx: pip install 'laelaps_dmc[mjx]' "
                      f"(import failed: {e})") from e

from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc.control import kinematics
from laelaps_dmc.env import metrics as metrics_lib, rewards, scene, suite
from laelaps_dmc.env.config import TaskConfig
from laelaps_dmc.control.controller import ACTION_LOWER, ACTION_UPPER, NOMINAL_LEG_ACTION, per_actuator
from laelaps_dmc.control.energy import GRAVITY
from laelaps_dmc.env.robot import ACTUATOR_JOINT_TYPES, ANKLE_PRELOAD, LEGS, TOTAL_MASS, Laelaps, asset_path

#: Tasks the MJX backend runs: level ground (the scene's floor), the eq. (10) action.
SUPPORTED_TASKS = tuple(name for _, name in suite.BENCHMARKING)
#: Per IMU sample: velocimeter (3), gyro (3), roll-pitch-yaw (3): the eq. (11) channels in `IMU_KEYS` order.
IMU_CHANNELS = 9
#: The nominal trot (12,) [m] (`Trot.nominal_action`).
NOMINAL_ACTION = np.tile(NOMINAL_LEG_ACTION, 4)
#: Reward variant -> index into `JAX_REWARD_NAMES` (the index is data, so all variants share one compilation).
JAX_REWARD_NAMES = tuple(rewards.REWARDS)


def _LAPACK_DEADLOCK(version: str) -> bool:
    """jax 0.10.0-0.11.0 run batched CPU LAPACK kernels on XLA's intra-op pool and block on it: a batch-64 agent step
    hung here with every thread parked (gdb: `lapack_dpotrf_ffi` -> `ParallelBatchMap` -> `BlockingCounter::Wait`);
    jax 0.9.x has no such path and 0.11.1 compiles it out of open-source builds."""
    parts = tuple(int(p) for p in version.split(".")[:3] if p.isdigit())
    return (0, 10, 0) <= parts <= (0, 11, 0)


# ====================================================================================================================
# The model: assets/scene.xml with the suite's drivetrain
# ====================================================================================================================

def _scalar(value) -> float:
    return float(np.atleast_1d(np.asarray(value, float))[0])


def build_model(drivetrain=None, ankle_preload: float = ANKLE_PRELOAD,
                total_mass: float = TOTAL_MASS) -> mujoco.MjModel:
    """`assets/scene.xml` compiled with the drivetrain (armature, damping, frictionloss, ctrlrange, forcerange), the
    ankle-spring rest length and the trunk mass that `robot.Laelaps` writes into the composer model.

    The numbers come from a `Laelaps` entity built with the same arguments, so both paths share one physics.
    """
    robot = Laelaps(drivetrain=drivetrain, ankle_preload=ankle_preload, total_mass=total_mass)
    spec = mujoco.MjSpec.from_file(asset_path(scene.SCENE_FILE))
    for element in robot.hip_joints + robot.knee_motor_joints:
        joint = spec.joint(element.name)
        joint.armature = _scalar(element.armature)
        damping = np.array(joint.damping, float)
        damping[0] = _scalar(element.damping)
        joint.damping = damping
        joint.frictionloss = _scalar(element.frictionloss)
    for element in robot.actuators:
        actuator = spec.actuator(element.name)
        actuator.ctrlrange = [float(v) for v in element.ctrlrange]
        actuator.forcerange = [float(v) for v in element.forcerange]
    for element in robot.ankle_springs:
        length = float(np.atleast_1d(element.springlength)[0])
        spec.tendon(element.name).springlength = [length, length]
    spec.body(robot.trunk.name).mass = float(robot.trunk.inertial.mass)
    return spec.compile()


class Layout(NamedTuple):
    """Addresses in the scene model (hashable: part of the jit's static arguments)."""

    qpos_adr: Tuple[int, ...]  #: qpos of the 8 actuated joints, actuator order
    dof_adr: Tuple[int, ...]   #: qvel of the same joints
    act_idx: Tuple[int, ...]   #: actuator ids in actuator order (RF hip, RF knee, ...)
    root_qpos: int             #: qpos address of the free joint (x, y, z, qw, qx, qy, qz)
    root_dof: int              #: qvel address of the free joint (v world, omega local)


def model_layout(model: mujoco.MjModel) -> Layout:
    names = [f"{leg}_{jt}" for leg in LEGS for jt in ("hip", "knee")]
    act_idx = tuple(int(model.actuator(n).id) for n in names)
    joints = [int(model.actuator_trnid[a, 0]) for a in act_idx]
    expected = [f"{leg}_{'hip' if jt == 'hip' else 'knee_motor'}" for leg in LEGS for jt in ("hip", "knee")]
    got = [model.joint(j).name for j in joints]
    if got != expected:
        raise ValueError(f"actuators drive {got}, expected {expected}")
    root = int(model.joint("root").id)
    return Layout(qpos_adr=tuple(int(model.jnt_qposadr[j]) for j in joints),
                  dof_adr=tuple(int(model.jnt_dofadr[j]) for j in joints), act_idx=act_idx,
                  root_qpos=int(model.jnt_qposadr[root]), root_dof=int(model.jnt_dofadr[root]))


# ====================================================================================================================
# The controller in JAX (controller.py, planner.py, kinematics.py)
# ====================================================================================================================

def toe_targets(t, x0, y0, a, T_sw, T_st, b, dir_leg, phase_offsets):
    """`TrotPlanner.toe_targets` (eqs. 3-5) in JAX: (x, y, xdot, ydot, swing), each t.shape + (4,)."""
    T_step = T_sw + T_st
    tt = jnp.mod(t[..., None] + phase_offsets, T_step)
    swing = tt < T_sw
    sign = 1.0 - 2.0 * dir_leg
    theta = 0.5 * jnp.pi * (jnp.cos(jnp.pi * tt / T_sw) + 1.0)
    theta_dot = -0.5 * jnp.pi * (jnp.pi / T_sw) * jnp.sin(jnp.pi * tt / T_sw)
    x_sw = x0 + a * jnp.cos(theta + dir_leg * jnp.pi)
    y_sw = y0 + b * jnp.sin(theta)
    xdot_sw = -a * jnp.sin(theta + dir_leg * jnp.pi) * theta_dot
    ydot_sw = b * jnp.cos(theta) * theta_dot
    v_st = 2.0 * a / T_st
    x_st = x0 + sign * (a - (tt - T_sw) * v_st)
    xdot_st = -sign * v_st * jnp.ones_like(tt)
    return (jnp.where(swing, x_sw, x_st), jnp.where(swing, y_sw, y0), jnp.where(swing, xdot_sw, xdot_st),
            jnp.where(swing, ydot_sw, 0.0), swing)


def inverse_kinematics(x, y, l1=kinematics.L1, l2=kinematics.L2, knee_range=kinematics.KNEE_RANGE):
    """`kinematics.inverse` (with the workspace projection) in JAX: (q_hip, q_arm, clipped)."""
    r_min, r_max = kinematics.reach_limits(l1, l2, knee_range)
    r = jnp.hypot(x, y)
    r_safe = jnp.where(r > 0, r, 1.0)
    clipped = (r < r_min) | (r > r_max)
    scale = jnp.where(r > 0, jnp.clip(r, r_min, r_max) / r_safe, 1.0)
    x, y = jnp.where(r > 0, x * scale, 0.0), jnp.where(r > 0, y * scale, -r_min)
    cos_qc = jnp.clip((x**2 + y**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    q_c = jnp.arccos(cos_qc)
    beta = jnp.arctan2(-x, -y)
    q_hip = beta - jnp.arctan2(l2 * jnp.sin(q_c), l1 + l2 * cos_qc)
    return q_hip, q_hip + q_c, clipped


def joint_velocities(q_hip, q_arm, xdot, ydot, l1=kinematics.L1, l2=kinematics.L2):
    """`kinematics.joint_velocities` in JAX: qdot = J^-1 v."""
    j11, j12 = -l1 * jnp.cos(q_hip), -l2 * jnp.cos(q_arm)
    j21, j22 = l1 * jnp.sin(q_hip), l2 * jnp.sin(q_arm)
    det = j11 * j22 - j12 * j21
    return (j22 * xdot - j12 * ydot) / det, (-j21 * xdot + j11 * ydot) / det


def plan(params: "Params", tick_count, action, ticks_per_step: int):
    """`TrotController.plan` in JAX: (q_des, qdot_des) of shape (ticks_per_step, 8) and the clipped-target count."""
    x0, y0, a = action.reshape(4, 3).T
    t = (tick_count + jnp.arange(ticks_per_step)) * params.pv_timestep
    tx, ty, txd, tyd, _ = toe_targets(t, x0, y0, a, params.T_sw, params.T_st, params.b, params.dir_leg,
                                      params.phase_offsets)
    q_hip, q_arm, clipped = inverse_kinematics(tx, ty)
    # A projected target moves radially: drop the radial part of its velocity (as the numpy controller does).
    r2 = tx**2 + ty**2
    radial = (txd * tx + tyd * ty) / jnp.where(clipped, r2, 1.0)
    txd = jnp.where(clipped, txd - radial * tx, txd)
    tyd = jnp.where(clipped, tyd - radial * ty, tyd)
    qd_hip, qd_arm = joint_velocities(q_hip, q_arm, txd, tyd)
    q_des = jnp.stack([q_hip, q_arm], axis=-1).reshape(ticks_per_step, 8)
    qdot_des = jnp.stack([qd_hip, qd_arm], axis=-1).reshape(ticks_per_step, 8)
    return q_des, qdot_des, jnp.sum(clipped)


def pv_torque(q_des, qdot_des, q, qdot, kp, kv, torque_limit):
    """`controller.pv_torque` in JAX: Kp (q_des - q) + Kv (qdot_des - qdot), saturated at +-torque_limit."""
    tau = kp * (q_des - q) + kv * (qdot_des - qdot)
    return jnp.minimum(jnp.maximum(tau, -torque_limit), torque_limit)


# ====================================================================================================================
# Energy (energy.py) and the reward registry (rewards.py) in JAX
# ====================================================================================================================

def simpson(y, dt):
    """`energy.simpson` along axis 0 (an odd number >= 3 of samples)."""
    return dt / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum(axis=0) + 2.0 * y[2:-1:2].sum(axis=0))


def step_energies(tau, qdot, dt, ratio, torque_constant, resistance):
    """Eq. (6) over (n + 1, 8) samples: (E_act, E_el, joint-acceleration integral), as `EnergyMeter.finish_step`."""
    tau_m, qdot_m = tau / ratio, qdot * ratio
    e_act = simpson(jnp.abs(tau_m * qdot_m).sum(axis=-1), dt)
    e_el = simpson(((tau_m / torque_constant) ** 2 * resistance).sum(axis=-1), dt)
    qdd = jnp.diff(qdot, axis=0) / dt
    return e_act, e_el, jnp.sum(qdd**2) * dt


class Record(NamedTuple):
    """`rewards.StepRecord` as arrays (batched or not)."""

    e_act: Any
    e_el: Any
    joint_accel_integral: Any
    dx: Any
    abs_y_prev: Any
    abs_y_now: Any
    dx_ep: Any
    failed: Any

    @property
    def e_tot(self):
        return self.e_act + self.e_el


def _progress_terms(r: Record, w):
    return {"x": jnp.where(r.failed, 0.0, w["w_x"] * jnp.abs(r.dx)), "y": -w["w_y"] * (r.abs_y_now - r.abs_y_prev)}


def _energy_per_distance(energy, r: Record, w):
    return -w["w_en"] * energy / (jnp.maximum(r.dx_ep, 0.0) + w["eps"])


def _total(channels):
    return sum(channels.values()), channels


#: The JAX twin of each `rewards.REWARDS` entry: (record, weights dict) -> (reward, {channel: value}); a test checks
#: that every registry entry has one and that both agree.
JAX_REWARDS = {
    "energy_total": lambda r, w: _total({**_progress_terms(r, w), "energy": _energy_per_distance(r.e_tot, r, w)}),
    "energy_mechanical": lambda r, w: _total({**_progress_terms(r, w),
                                              "energy": _energy_per_distance(r.e_act, r, w)}),
    "progress": lambda r, w: _total(_progress_terms(r, w)),
    "joint_accel": lambda r, w: _total({**_progress_terms(r, w),
                                        "joint_accel": -w["w_acc"] * r.joint_accel_integral}),
}
#: Every channel of every variant (a variant leaves the others at 0).
ALL_CHANNELS = tuple(dict.fromkeys(c for name in JAX_REWARD_NAMES for c in rewards.channels(name)))


def reward_by_index(index, record: Record, weights):
    """(reward, {channel: value} over `ALL_CHANNELS`) of variant `JAX_REWARD_NAMES[index]`; `index` is data."""
    def branch(fn):
        def run(r):
            reward, channels = fn(r, weights)
            zero = jnp.zeros_like(reward)
            return reward, {c: jnp.asarray(channels.get(c, zero), reward.dtype) for c in ALL_CHANNELS}
        return run
    missing = [n for n in JAX_REWARD_NAMES if n not in JAX_REWARDS]
    if missing:
        raise NotImplementedError(f"reward variants {missing} have no JAX twin in laelaps_dmc.mjx.backend.JAX_REWARDS")
    return jax.lax.switch(index, [branch(JAX_REWARDS[n]) for n in JAX_REWARD_NAMES], record)


# ====================================================================================================================
# Task parameters and the per-environment state
# ====================================================================================================================

class Params(NamedTuple):
    """The task as data (unbatched): one compiled step serves every task of `SUPPORTED_TASKS`."""

    kp: Any
    kv: Any
    torque_limit: Any
    ratio: Any
    torque_constant: Any
    resistance: Any
    T_sw: Any
    T_st: Any
    b: Any
    dir_leg: Any
    phase_offsets: Any
    pv_timestep: Any
    control_timestep: Any
    action_low: Any
    action_high: Any
    weights: Dict[str, Any]
    reward_index: Any
    goal_distance: Any
    fall_height: Any
    fall_angle: Any
    max_steps: Any
    init_yaw_noise: Any
    mass: Any
    home_qpos: Any


class Static(NamedTuple):
    """The jit's static arguments: loop lengths, sampling ticks, addresses (hashable)."""

    ticks_per_step: int
    substeps_per_tick: int
    sample_ticks: Tuple[int, ...]  #: ticks after which the IMU is sampled (0-based, within the step)
    history: int
    layout: Layout


class State(NamedTuple):
    """One environment's state (a leading batch axis in the batched functions)."""

    data: Any            #: mjx.Data
    tick_count: Any      #: control ticks since the episode start
    steps: Any           #: agent steps since the episode start
    x_start: Any         #: trunk x at the episode start [m]
    max_abs_yaw: Any     #: largest |yaw| so far [rad]
    episode_mechanical: Any
    episode_electrical: Any
    history: Any         #: (history, 9) IMU frames, oldest first (eq. 11)
    key: Any             #: this environment's PRNG key


def time_limit_steps(config: TaskConfig, time_limit: Optional[float] = None) -> int:
    """Agent steps until the environment's time limit ends the episode: `suite.load`'s default
    `config.time_limit - dt / 2`, or an explicit environment `time_limit` [s]."""
    limit = config.time_limit - 0.5 * config.physics_timestep if time_limit is None else float(time_limit)
    n, t = 0, 0.0
    while t < limit:  # the same float accumulation as the physics clock, step by step
        n += 1
        t = n * config.control_timestep
    return n


def task_params(task_name: str, task_kwargs: Optional[Dict[str, Any]] = None, model: Optional[mujoco.MjModel] = None,
                dtype=None) -> Tuple[Params, Static, TaskConfig]:
    """(Params, Static, TaskConfig) of `task_name` with suite task arguments; the robot arguments (`drivetrain`,
    ...) shape `model` (default `build_model(...)` of them) and the energy constants."""
    if task_name not in SUPPORTED_TASKS:
        raise ValueError(f"the MJX backend runs the level-ground tasks {list(SUPPORTED_TASKS)}, not {task_name!r}")
    task_kwargs = dict(task_kwargs or {})
    robot_kwargs = {k: task_kwargs.pop(k) for k in ("drivetrain", "ankle_preload", "total_mass") if k in task_kwargs}
    task_kwargs.pop("random", None)
    config = suite.task_config(task_name, **task_kwargs)
    if config.randomization.enabled:
        raise ValueError("the MJX backend does not run domain randomisation (randomize_* task arguments)")
    if config.step_progress:
        raise ValueError("the MJX backend does not add the step_progress observation")
    if abs(config.physics_timestep - scene.timestep()) > 1e-12:
        raise ValueError(f"physics_timestep={config.physics_timestep} differs from assets/scene.xml's "
                         f"{scene.timestep()} s, which the MJX model uses")
    model = model if model is not None else build_model(**robot_kwargs)
    dtype = dtype or jnp.zeros(()).dtype
    layout = model_layout(model)
    f = lambda v: jnp.asarray(np.asarray(v, np.float64), dtype)
    drivetrain = drivetrain_lib.load_drivetrain(robot_kwargs.get("drivetrain"))
    per_act = lambda field: f(drivetrain.per_actuator(field, ACTUATOR_JOINT_TYPES))
    # Torque limits and energy constants from the compiled model / the drivetrain table, as the task reads them.
    torque_limit = model.actuator_ctrlrange[list(layout.act_idx), 1]
    key = model.key(scene.HOME_KEY)
    obs_ticks = config.observation_substeps // config.substeps_per_tick
    n = config.ticks_per_step
    params = Params(
        kp=f(per_actuator(config.kp)), kv=f(per_actuator(config.kv)), torque_limit=f(torque_limit),
        ratio=per_act("ratio"), torque_constant=per_act("torque_constant"), resistance=per_act("winding_resistance"),
        T_sw=f(config.gait.T_sw), T_st=f(config.gait.T_st), b=f(config.gait.b), dir_leg=f(config.gait.dir_leg),
        phase_offsets=f(config.gait.phase_offsets), pv_timestep=f(config.pv_timestep),
        control_timestep=f(config.control_timestep), action_low=f(ACTION_LOWER), action_high=f(ACTION_UPPER),
        weights={k: f(v) for k, v in dataclasses.asdict(config.weights).items()},
        reward_index=jnp.asarray(JAX_REWARD_NAMES.index(config.reward), jnp.int32),
        goal_distance=f(config.goal_distance), fall_height=f(config.fall_height), fall_angle=f(config.fall_angle),
        max_steps=jnp.asarray(time_limit_steps(config), jnp.int32), init_yaw_noise=f(config.init_yaw_noise),
        mass=f(np.sum(model.body_mass)), home_qpos=f(key.qpos))
    static = Static(ticks_per_step=n, substeps_per_tick=config.substeps_per_tick,
                    sample_ticks=tuple(k for k in range(n) if (k + 1) % obs_ticks == 0), history=config.history,
                    layout=layout)
    return params, static, config


# ====================================================================================================================
# IMU, reset and the agent step (one environment; the batched versions vmap these)
# ====================================================================================================================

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


def initial_qpos(params: Params, yaw, layout: Layout):
    """The home keyframe turned by `yaw` about z (what `Trot.initialize_episode` sets on level ground)."""
    half = 0.5 * yaw
    quat = jnp.stack([jnp.cos(half), jnp.zeros_like(half), jnp.zeros_like(half), jnp.sin(half)])
    r = layout.root_qpos
    return params.home_qpos.at[r + 3:r + 7].set(quat)


def flat_observation(history):
    """The eq. (11) vector of a (history, 9) frame buffer: each IMU key's frames time-major, keys in `IMU_KEYS`
    order (`observations.flatten_observation`)."""
    h = history.shape[-2]
    return jnp.swapaxes(history.reshape(history.shape[:-2] + (h, 3, 3)), -3, -2).reshape(history.shape[:-2] + (-1,))


def reset_one(template, params: Params, static: Static, key, yaw=None) -> State:
    """A new episode from the home stance with yaw ~ U(-init_yaw_noise, init_yaw_noise) (or the given `yaw`)."""
    key, sub = jax.random.split(key)
    if yaw is None:
        yaw = jax.random.uniform(sub, (), params.T_sw.dtype, -1.0, 1.0) * params.init_yaw_noise
    qpos = initial_qpos(params, jnp.asarray(yaw, params.T_sw.dtype), static.layout)
    zeros = jnp.zeros_like(template.qvel)
    data = template.replace(qpos=qpos, qvel=zeros, ctrl=jnp.zeros_like(template.ctrl), time=jnp.zeros_like(template.time),
                            qacc_warmstart=zeros, act=jnp.zeros_like(template.act))
    sample = imu(qpos, zeros, static.layout)
    history = jnp.zeros((static.history, IMU_CHANNELS), qpos.dtype).at[-1].set(sample)  # composer: zeros + now
    zero = jnp.zeros((), qpos.dtype)
    return State(data=data, tick_count=jnp.zeros((), jnp.int32), steps=jnp.zeros((), jnp.int32),
                 x_start=qpos[static.layout.root_qpos], max_abs_yaw=jnp.abs(jnp.asarray(yaw, qpos.dtype)),
                 episode_mechanical=zero, episode_electrical=zero, history=history, key=key)


def zero_metrics(params: Params, static: Static, state: State) -> Dict[str, Any]:
    """The task metrics after a reset (`Trot._zero_metrics`), over `ALL_CHANNELS`."""
    zero = jnp.zeros_like(state.max_abs_yaw)
    out = {k: zero for k in metrics_lib.TASK_METRIC_KEYS}
    out.update({metrics_lib.REWARD_CHANNEL_PREFIX + c: zero for c in ALL_CHANNELS})
    out["cost_of_transport"] = zero + metrics_lib.COT_UNDEFINED
    out["max_abs_yaw"] = state.max_abs_yaw
    out["lateral_position"] = state.data.qpos[static.layout.root_qpos + 1]
    return out


def step_one(model, params: Params, static: Static, state: State, action):
    """One agent step of one environment: (new state, outputs) with outputs {"observation" (history * 9,),
    "reward", "terminated", "truncated", "metrics", "record", "samples"}."""
    lay = static.layout
    qadr, dadr, act = (jnp.array(v) for v in (lay.qpos_adr, lay.dof_adr, lay.act_idx))
    action = jnp.clip(action, params.action_low, params.action_high)
    q_des, qdot_des, n_clipped = plan(params, state.tick_count, action, static.ticks_per_step)
    x_prev, y_prev = state.data.qpos[lay.root_qpos], state.data.qpos[lay.root_qpos + 1]
    substep = lambda _, d: _mjx.step(model, d)

    def tick(data, targets):
        qd = data.qvel[dadr]
        tau = pv_torque(targets[0], targets[1], data.qpos[qadr], qd, params.kp, params.kv, params.torque_limit)
        data = data.replace(ctrl=data.ctrl.at[act].set(tau))
        data = jax.lax.fori_loop(0, static.substeps_per_tick, substep, data)
        return data, (tau, qd, imu(data.qpos, data.qvel, lay))

    data, (taus, qds, imus) = jax.lax.scan(tick, state.data, (q_des, qdot_des))
    qdot_end = data.qvel[dadr]
    tau_s = jnp.concatenate([taus, taus[-1:]])  # the last tick's torque held to the end (zero-order hold)
    qdot_s = jnp.concatenate([qds, qdot_end[None]])
    e_act, e_el, jai = step_energies(tau_s, qdot_s, params.pv_timestep, params.ratio, params.torque_constant,
                                     params.resistance)
    history = jnp.concatenate([state.history, imus[jnp.array(static.sample_ticks)]])[-static.history:]
    # Position, failure (Floor: ground at 0, always on the track), goal, time limit.
    qpos = data.qpos
    x, y, z = qpos[lay.root_qpos], qpos[lay.root_qpos + 1], qpos[lay.root_qpos + 2]
    quat = qpos[lay.root_qpos + 3:lay.root_qpos + 7]
    roll, pitch, yaw = quat_to_rpy(quat / jnp.linalg.norm(quat))
    failed = (z < params.fall_height) | (jnp.abs(roll) > params.fall_angle) | (jnp.abs(pitch) > params.fall_angle)
    dx_ep = x - state.x_start
    reached = dx_ep >= params.goal_distance
    tick_count = state.tick_count + static.ticks_per_step
    steps = state.steps + 1
    record = Record(e_act=e_act, e_el=e_el, joint_accel_integral=jai, dx=x - x_prev, abs_y_prev=jnp.abs(y_prev),
                    abs_y_now=jnp.abs(y), dx_ep=dx_ep, failed=failed)
    reward, channels = reward_by_index(params.reward_index, record, params.weights)
    max_abs_yaw = jnp.maximum(state.max_abs_yaw, jnp.abs(yaw))
    ep_mech, ep_el = state.episode_mechanical + e_act, state.episode_electrical + e_el
    ep_tot = ep_mech + ep_el  # EnergyMeter sums E_tot per step; the difference is rounding (< 1e-12 J)
    elapsed = tick_count * params.pv_timestep
    cot = jnp.where(dx_ep > 0, ep_tot / (params.mass * GRAVITY * jnp.where(dx_ep > 0, dx_ep, 1.0)),
                    metrics_lib.COT_UNDEFINED)
    metrics = {
        "distance": dx_ep, "energy_total": ep_tot, "energy_mechanical": ep_mech, "energy_electrical": ep_el,
        "cost_of_transport": cot, "speed": dx_ep / elapsed, "max_abs_yaw": max_abs_yaw, "lateral_position": y,
        "success": reached.astype(x.dtype), "fallen": failed.astype(x.dtype),
        "step_energy_total": e_act + e_el, "step_energy_mechanical": e_act, "step_energy_electrical": e_el,
        "step_joint_accel_integral": jai, "step_ik_clipped": n_clipped.astype(x.dtype),
        "step_speed": (x - x_prev) / params.control_timestep, "reward": reward,
    }
    metrics.update({metrics_lib.REWARD_CHANNEL_PREFIX + c: v for c, v in channels.items()})
    terminated = failed
    truncated = ~failed & (reached | (steps >= params.max_steps))
    new_state = State(data=data, tick_count=tick_count, steps=steps, x_start=state.x_start, max_abs_yaw=max_abs_yaw,
                      episode_mechanical=ep_mech, episode_electrical=ep_el, history=history, key=state.key)
    out = {"observation": flat_observation(history), "reward": reward, "terminated": terminated, "truncated": truncated,
           "metrics": metrics, "record": record, "samples": (tau_s, qdot_s)}
    return new_state, out


# ====================================================================================================================
# Batched, jitted entry points
# ====================================================================================================================

#: vmap axes of `Params`: shared by the batch, except the reward variant (one per environment).
_PARAMS_AXES = Params(**{f: None for f in Params._fields})._replace(reward_index=0)


@functools.partial(jax.jit, static_argnums=(2,))
def _batched_step(model, params, static, state, action):
    return jax.vmap(step_one, in_axes=(None, _PARAMS_AXES, None, 0, 0))(model, params, static, state, action)


@functools.partial(jax.jit, static_argnums=(2,))
def _batched_reset(template, params, static, state, mask):
    """Resets the environments where `mask` (N,) is True; the others keep their state, untouched."""
    keys = state.key
    fresh = jax.vmap(reset_one, in_axes=(None, None, None, 0))(template, params, static, keys)
    pick = lambda new, old: jnp.where(mask.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)
    new_state = jax.tree.map(pick, fresh, state)
    # An environment that is not reset keeps its key too (jnp.where above): its random sequence is its own.
    metrics = jax.vmap(zero_metrics, in_axes=(None, None, 0))(params, static, new_state)
    return new_state, flat_observation(new_state.history), metrics


@functools.partial(jax.jit, static_argnums=(2,))
def _batched_reset_yaw(template, params, static, keys, yaw):
    state = jax.vmap(reset_one, in_axes=(None, None, None, 0, 0))(template, params, static, keys, yaw)
    metrics = jax.vmap(zero_metrics, in_axes=(None, None, 0))(params, static, state)
    return state, flat_observation(state.history), metrics


def _cast_tree(tree, float_dtype, like=None):
    """Float leaves to `float_dtype`; with `like` (a tree of ShapeDtypeStructs), every leaf to its dtype."""
    if like is not None:
        return jax.tree.map(lambda x, s: jnp.asarray(x, s.dtype), tree, like)
    def cast(x):
        if isinstance(x, (jax.Array, np.ndarray)) and jnp.issubdtype(x.dtype, jnp.floating):
            return jnp.asarray(x, float_dtype)
        return x
    return jax.tree.map(cast, tree)


class BatchedTrot:
    """N Laelaps trotting on level ground, stepped together by one compiled MJX program.

    Args:
      task_name: one of `SUPPORTED_TASKS`, or N of them (a batch may mix the reward variants: the tasks must agree on
        every other setting).
      num_envs: N.
      seed: PRNG seed; environment i draws from `fold_in(PRNGKey(seed), i)`, so its episodes do not depend on N.
      task_kwargs: suite task arguments (TaskConfig fields; `drivetrain`, `ankle_preload`, `total_mass` shape the
        model as in `suite.load`).
      float64: run the physics in float64 (turns on `jax_enable_x64`, process-wide). None (default): float64 on
        a CPU backend (more accurate, and faster there: the solver converges) or when x64 is already on; float32
        on a GPU.
      device: a jax device (default: JAX's default device).

    Methods take and return jax arrays with a leading batch axis: `reset(mask)` -> (observation (N, 90), metrics),
    `step(action (N, 12) [m])` -> dict (see `step_one`).
    """

    def __init__(self, task_name: str = "trot_energy", num_envs: int = 1, seed: int = 0,
                 task_kwargs: Optional[Dict[str, Any]] = None, float64: Optional[bool] = None, device=None):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs={num_envs} must be >= 1")
        if float64 is None:
            float64 = bool(jax.config.jax_enable_x64) or jax.default_backend() == "cpu"
        if jax.default_backend() == "cpu" and _LAPACK_DEADLOCK(jax.__version__):
            warnings.warn(f"jax {jax.__version__} on the CPU: its batched LAPACK Cholesky (the Newton solver's) can "
                          "deadlock (seen here at num_envs=64); use jax < 0.10 or >= 0.11.1 (pip install "
                          "'laelaps_dmc[mjx]' picks one)", RuntimeWarning, stacklevel=2)
        if float64 and not jax.config.jax_enable_x64:
            jax.config.update("jax_enable_x64", True)
        self.float_dtype = jnp.float64 if float64 else jnp.float32
        self.num_envs = int(num_envs)
        names = (task_name,) * self.num_envs if isinstance(task_name, str) else tuple(task_name)
        if len(names) != self.num_envs:
            raise ValueError(f"{len(names)} task names for num_envs={self.num_envs}")
        self.task_names, self.task_name = names, names[0]
        task_kwargs = dict(task_kwargs or {})
        robot_kwargs = {k: task_kwargs[k] for k in ("drivetrain", "ankle_preload", "total_mass") if k in task_kwargs}
        self.mj_model = build_model(**robot_kwargs)
        self.device = device if device is not None else jax.devices()[0]
        with jax.default_device(self.device):
            params, self.static, self.config = task_params(names[0], task_kwargs, self.mj_model, self.float_dtype)
            indices = []
            for name in names:
                config = task_params(name, task_kwargs, self.mj_model, self.float_dtype)[2]
                if dataclasses.replace(config, reward=self.config.reward) != self.config:
                    raise ValueError(f"tasks {names[0]!r} and {name!r} differ beyond the reward")
                indices.append(JAX_REWARD_NAMES.index(config.reward))
            self.params = params._replace(reward_index=jnp.asarray(indices, jnp.int32))
            mj_data = mujoco.MjData(self.mj_model)
            mujoco.mj_resetDataKeyframe(self.mj_model, mj_data, self.mj_model.key(scene.HOME_KEY).id)
            mujoco.mj_forward(self.mj_model, mj_data)
            model = _cast_tree(_mjx.put_model(self.mj_model), self.float_dtype)
            data = _cast_tree(_mjx.put_data(self.mj_model, mj_data), self.float_dtype)
            # mjx.step's output dtypes (int64 indices under x64): the scan's carry must keep them.
            self.template = _cast_tree(data, None, like=jax.eval_shape(_mjx.step, model, data))
            self.model = model
            self.keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(int(seed)), i))(
                jnp.arange(self.num_envs))
            self.state, self.observation, self.metrics = _batched_reset(
                self.template, self.params, self.static, self._seed_state(self.keys), jnp.ones(self.num_envs, bool))

    def _seed_state(self, keys):
        one = reset_one(self.template, self.params, self.static, keys[0])
        state = jax.tree.map(lambda x: jnp.broadcast_to(x, (self.num_envs,) + x.shape), one)
        return state._replace(key=keys)

    @property
    def metric_keys(self) -> Tuple[str, ...]:
        """`Trot.metric_keys` of the first environment's task (schema keys, then its reward's channels)."""
        return metrics_lib.task_metric_keys(rewards.channels(self.config.reward))

    @property
    def observation_dim(self) -> int:
        return self.static.history * IMU_CHANNELS

    def seed(self, seed: int) -> None:
        """New per-environment keys and a reset of every environment."""
        self.keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(int(seed)), i))(
            jnp.arange(self.num_envs))
        self.state = self.state._replace(key=self.keys)
        self.reset()

    def reset(self, mask=None):
        """Resets the environments where `mask` (N,) bool is True (all when None). Returns (observation, metrics)."""
        mask = jnp.ones(self.num_envs, bool) if mask is None else jnp.asarray(mask, bool).reshape(self.num_envs)
        self.state, obs, metrics = _batched_reset(self.template, self.params, self.static, self.state, mask)
        return obs, metrics

    def reset_to(self, yaw):
        """Resets every environment to the home stance with the given initial yaws (N,) [rad] (tests)."""
        yaw = jnp.asarray(yaw, self.float_dtype).reshape(self.num_envs)
        keys = self.state.key
        self.state, obs, metrics = _batched_reset_yaw(self.template, self.params, self.static, keys, yaw)
        return obs, metrics

    def step(self, action):
        """One agent step of every environment with physical actions (N, 12) [m] (clipped to eq. 10)."""
        action = jnp.asarray(action, self.float_dtype).reshape(self.num_envs, -1)
        self.state, out = _batched_step(self.model, self.params, self.static, self.state, action)
        return out
