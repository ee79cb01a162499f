"""A batched MJX backend: N Laelaps II robots stepped together in JAX.

The same agent step as the MuJoCo path (`docs/architecture.md`, "One agent step as data"), written in JAX so that
one `jax.jit`-compiled program advances a whole batch:

    action (12,) [m] -> clipped to the eq. (10) box
      -> `plan`: planner eqs. (3)-(5), IK with the workspace projection, joint-velocity targets (250 ticks x 8)
      -> `jax.lax.scan` over the 250 ticks: the PV law with its saturation (`pv_torque`), ctrl, 10 x `mjx.step`,
         the energy sample (tau, qdot at the tick's start) and the IMU sample (every `observation_period`)
      -> `step_energies`: Simpson's rule over the 251 samples, eq. (6), the joint-acceleration integral
      -> `StepRecord` -> the reward variants of `laelaps_dmc.env.rewards` (`JAX_REWARDS`, one per registry entry)
      -> termination (fall, goal, time limit), the task metrics (`laelaps_dmc.env.metrics`), the eq. (11) history.

This module gathers the backend's names; each concept lives in its own module of `laelaps_dmc.mjx`:

    `model`         `build_model` (assets/scene.xml with the suite's drivetrain), `Layout`, `Params`, `Static`,
                    `task_params`, `time_limit_steps`, `SUPPORTED_TASKS`
    `control`       the controller in JAX: `toe_targets` (eqs. 3-5), `inverse_kinematics`, `joint_velocities`,
                    `plan`, `pv_torque`, `NOMINAL_ACTION`
    `energy`        `simpson`, `step_energies` (eq. 6)
    `rewards`       `Record`, `JAX_REWARDS`, `JAX_REWARD_NAMES`, `ALL_CHANNELS`, `reward_by_index`
    `observations`  the IMU and the eq. (11) vector: `imu`, `quat_to_rpy`, `flat_observation`, `IMU_CHANNELS`
    `step`          one environment: `State`, `reset_one`, `step_one`, `zero_metrics`, `initial_qpos`
    `batched`       `BatchedTrot` and its jitted, vmapped entry points (`_batched_step`, `_batched_reset`, ...)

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

# First, so that a missing jax fails here with the install command (`_jax`), before any module below.
from laelaps_dmc.mjx._jax import jax, jnp  # noqa: F401
from laelaps_dmc.mjx.batched import (  # noqa: F401
    _LAPACK_DEADLOCK, _PARAMS_AXES, BatchedTrot, _batched_reset, _batched_reset_yaw, _batched_step, _cast_tree)
from laelaps_dmc.mjx.control import (  # noqa: F401
    NOMINAL_ACTION, inverse_kinematics, joint_velocities, plan, pv_torque, toe_targets)
from laelaps_dmc.mjx.energy import simpson, step_energies  # noqa: F401
from laelaps_dmc.mjx.model import (  # noqa: F401
    SUPPORTED_TASKS, Layout, Params, Static, build_model, model_layout, task_params, time_limit_steps)
from laelaps_dmc.mjx.observations import IMU_CHANNELS, flat_observation, imu, quat_to_rpy  # noqa: F401
from laelaps_dmc.mjx.rewards import ALL_CHANNELS, JAX_REWARD_NAMES, JAX_REWARDS, Record, reward_by_index  # noqa: F401
from laelaps_dmc.mjx.step import State, initial_qpos, reset_one, step_one, zero_metrics  # noqa: F401
