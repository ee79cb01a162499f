"""One environment's episode in JAX: its state, its reset and its agent step (the batched versions vmap these).

The same agent step as the MuJoCo path (`docs/architecture.md`, "One agent step as data"):

    action (12,) [m] -> clipped to the eq. (10) box
      -> `plan`: planner eqs. (3)-(5), IK with the workspace projection, joint-velocity targets (250 ticks x 8)
      -> `jax.lax.scan` over the 250 ticks: the PV law with its saturation (`pv_torque`), ctrl, 10 x `mjx.step`,
         the energy sample (tau, qdot at the tick's start) and the IMU sample (every `observation_period`)
      -> `step_energies`: Simpson's rule over the 251 samples, eq. (6), the joint-acceleration integral
      -> `Record` -> the reward variant (`reward_by_index`)
      -> termination (fall, goal, time limit), the task metrics (`laelaps_dmc.env.metrics`), the eq. (11) history.
"""

from __future__ import annotations

from typing import Any, Dict, NamedTuple

from laelaps_dmc.control.energy import GRAVITY
from laelaps_dmc.env import metrics as metrics_lib
from laelaps_dmc.mjx._jax import jax, jnp, mjx as _mjx
from laelaps_dmc.mjx.control import plan, pv_torque
from laelaps_dmc.mjx.energy import step_energies
from laelaps_dmc.mjx.model import Layout, Params, Static
from laelaps_dmc.mjx.observations import IMU_CHANNELS, flat_observation, imu, quat_to_rpy
from laelaps_dmc.mjx.rewards import ALL_CHANNELS, Record, reward_by_index


class State(NamedTuple):
    """One environment's state (a leading batch axis in the batched functions)."""

    data: Any            #: mjx.Data
    tick_count: Any      #: control ticks since the episode start
    steps: Any           #: agent steps since the episode start
    x_start: Any         #: trunk x at the episode start [m]
    max_abs_yaw: Any     #: largest |yaw| so far [rad]
    episode_mechanical: Any
    episode_electrical: Any
    limit_ticks: Any     #: ticks from `Static.steady_tick` on with a torque at its limit (`torque_limit_share`)
    history: Any         #: (history, 9) IMU frames, oldest first (eq. 11)
    key: Any             #: this environment's PRNG key


def initial_qpos(params: Params, yaw, layout: Layout):
    """The home keyframe turned by `yaw` about z (what `Trot.initialize_episode` sets on level ground)."""
    half = 0.5 * yaw
    quat = jnp.stack([jnp.cos(half), jnp.zeros_like(half), jnp.zeros_like(half), jnp.sin(half)])
    r = layout.root_qpos
    return params.home_qpos.at[r + 3:r + 7].set(quat)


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
                 episode_mechanical=zero, episode_electrical=zero, limit_ticks=jnp.zeros((), jnp.int32),
                 history=history, key=key)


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
    # The torque beyond the soft share of each limit, held over each tick (`Trot._torque_excess_integral`).
    excess = jnp.maximum(jnp.abs(taus) - params.weights["soft_torque_limit"] * params.torque_limit, 0.0)
    record = Record(e_act=e_act, e_el=e_el, joint_accel_integral=jai, dx=x - x_prev, abs_y_prev=jnp.abs(y_prev),
                    abs_y_now=jnp.abs(y), dx_ep=dx_ep, failed=failed, weight=params.mass * GRAVITY,
                    torque_excess_integral=excess.sum() * params.pv_timestep,
                    action_change_sq=jnp.zeros_like(x))  # `w_action_rate` is MuJoCo-backend only (`task_params`)
    reward, channels = reward_by_index(params.reward_index, record, params.weights)
    # `Trot._steady_limit_ticks` / `_torque_limit_share`: ticks at a limit after the first gait cycle.
    steady = state.tick_count + jnp.arange(static.ticks_per_step) >= static.steady_tick
    at_limit = jnp.any(jnp.abs(taus) >= params.torque_limit - 1e-9, axis=1)
    limit_ticks = state.limit_ticks + jnp.sum(steady & at_limit).astype(jnp.int32)
    n_steady = tick_count - static.steady_tick
    limit_share = jnp.where(n_steady > 0, limit_ticks / jnp.maximum(n_steady, 1), 0.0).astype(x.dtype)
    max_abs_yaw = jnp.maximum(state.max_abs_yaw, jnp.abs(yaw))
    ep_mech, ep_el = state.episode_mechanical + e_act, state.episode_electrical + e_el
    ep_tot = ep_mech + ep_el  # EnergyMeter sums E_tot per step; the difference is rounding (< 1e-12 J)
    elapsed = tick_count * params.pv_timestep
    cot = jnp.where(dx_ep > 0, ep_tot / (params.mass * GRAVITY * jnp.where(dx_ep > 0, dx_ep, 1.0)),
                    metrics_lib.COT_UNDEFINED)
    metrics = {
        "distance": dx_ep, "energy_total": ep_tot, "energy_mechanical": ep_mech, "energy_electrical": ep_el,
        "cost_of_transport": cot, "speed": dx_ep / elapsed, "max_abs_yaw": max_abs_yaw, "lateral_position": y,
        "success": reached.astype(x.dtype), "fallen": failed.astype(x.dtype), "torque_limit_share": limit_share,
        "step_energy_total": e_act + e_el, "step_energy_mechanical": e_act, "step_energy_electrical": e_el,
        "step_joint_accel_integral": jai, "step_ik_clipped": n_clipped.astype(x.dtype),
        "step_speed": (x - x_prev) / params.control_timestep, "reward": reward,
    }
    metrics.update({metrics_lib.REWARD_CHANNEL_PREFIX + c: v for c, v in channels.items()})
    terminated = failed
    truncated = ~failed & (reached | (steps >= params.max_steps))
    new_state = State(data=data, tick_count=tick_count, steps=steps, x_start=state.x_start, max_abs_yaw=max_abs_yaw,
                      episode_mechanical=ep_mech, episode_electrical=ep_el, limit_ticks=limit_ticks, history=history,
                      key=state.key)
    out = {"observation": flat_observation(history), "reward": reward, "terminated": terminated, "truncated": truncated,
           "metrics": metrics, "record": record, "samples": (tau_s, qdot_s)}
    return new_state, out
