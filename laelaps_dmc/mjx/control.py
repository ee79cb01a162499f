"""The control stack in JAX: the twins of `laelaps_dmc.control` (planner, kinematics, controller).

    `toe_targets`          `TrotPlanner.toe_targets`, the toe trajectories of eqs. (3)-(5)
    `inverse_kinematics`   `kinematics.inverse` with the workspace projection
    `joint_velocities`     `kinematics.joint_velocities`, qdot = J^-1 v
    `plan`                 `TrotController.plan`: joint targets for every tick of one agent step
    `pv_torque`            `controller.pv_torque`, the PV law with its saturation

All but `plan` are elementwise over any leading shape; `plan` is one environment's (the batched step vmaps it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from laelaps_dmc.control import kinematics
from laelaps_dmc.control.controller import NOMINAL_LEG_ACTION
from laelaps_dmc.mjx._jax import jnp

if TYPE_CHECKING:  # for the annotation only: `plan` reads the fields it needs
    from laelaps_dmc.mjx.model import Params

#: The nominal trot (12,) [m] (`Trot.nominal_action`).
NOMINAL_ACTION = np.tile(NOMINAL_LEG_ACTION, 4)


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


def plan(params: Params, tick_count, action, ticks_per_step: int):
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
