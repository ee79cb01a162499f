"""The model and the task as data: `assets/scene.xml` with the suite's drivetrain, and the per-task parameters.

`build_model` applies the drivetrain, ankle preload and total mass the way `robot.Laelaps` applies them (a test
compares its compiled arrays with the composer model's); `model_layout` finds the addresses the agent step reads.
`task_params` turns a suite task into `Params` (arrays: gains, limits, gait, weights, reward index, termination) and
`Static` (the jit's static arguments): the compiled step does not depend on the task, only on `Static`.
Only the level-ground tasks with the eq. (10) action are supported (`SUPPORTED_TASKS`: the paper's four); domain
randomisation, `step_progress`, pushes, IMU noise and the privileged state are refused.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, NamedTuple, Optional, Tuple

import mujoco
import numpy as np

from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc.control.controller import ACTION_LOWER, ACTION_UPPER, per_actuator
from laelaps_dmc.env import scene, suite
from laelaps_dmc.env.config import TaskConfig
from laelaps_dmc.env.robot import ACTUATOR_JOINT_TYPES, ANKLE_PRELOAD, LEGS, TOTAL_MASS, Laelaps, asset_path
from laelaps_dmc.mjx._jax import jnp
from laelaps_dmc.mjx.rewards import JAX_REWARD_NAMES

#: Tasks the MJX backend runs: level ground (the scene's floor), the eq. (10) action.
SUPPORTED_TASKS = tuple(name for _, name in suite.BENCHMARKING)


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
    steady_tick: int  #: first tick counted by `torque_limit_share` (`TaskConfig.steady_tick`)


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
    for name in ("step_progress", "observe_last_action"):
        if getattr(config, name):
            raise ValueError(f"the MJX backend does not add the {name} observation (MuJoCo backend only)")
    for name, off in (("push", 0.0), ("imu_noise", 0.0), ("privileged_state", False), ("action_blend", 0.0),
                      ("torque_limit_termination", 0.0)):
        if getattr(config, name) != off:
            raise ValueError(f"the MJX backend does not run {name}={getattr(config, name)!r} (MuJoCo backend only)")
    if config.weights.speed_cap:
        raise ValueError(f"the MJX backend does not run speed_cap={config.weights.speed_cap!r} (its reward is eq. "
                         "8's uncapped progress; MuJoCo backend only)")
    if config.weights.w_action_rate:
        raise ValueError(f"the MJX backend does not run w_action_rate={config.weights.w_action_rate!r} (its agent "
                         "step keeps no previous action; MuJoCo backend only)")
    if config.weights.w_limit_hit:
        raise ValueError(f"the MJX backend does not run w_limit_hit={config.weights.w_limit_hit!r} (it does not count "
                         "the ticks at a torque limit; MuJoCo backend only)")
    if config.leg_groups != "leg":
        raise ValueError(f"the MJX backend takes eq. (10)'s action, one (x0, y0, a) per leg, not "
                         f"leg_groups={config.leg_groups!r} (MuJoCo backend only)")
    if config.gains_in_action:  # (gain_upper and phase_gains need it: TaskConfig)
        raise ValueError("gains_in_action=True puts the PV gains into the action, and the MJX backend runs the "
                         "paper's tasks, whose action has no gains (MuJoCo backend only)")
    if config.gait.swing_profile != "ellipse":
        raise ValueError(f"the MJX backend runs eq. (4)'s swing, not swing_profile={config.gait.swing_profile!r} "
                         "(MuJoCo backend only)")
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
                    layout=layout, steady_tick=config.steady_tick)
    return params, static, config
