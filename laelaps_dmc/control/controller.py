"""The trot controller below the agent (paper Fig. 4), in plain numpy: action (eq. 10) -> joint torques.

Per agent step the action (x0, y0, a) of each leg is constant and the planner is open-loop in time, so
`TrotController.plan` computes the joint targets of every 500 Hz tick of the step at once: the half-ellipse toe
targets (eqs. 3-5), inverse kinematics with the workspace projection, and the joint-velocity targets. Each tick then
only runs the PV law `pv_torque` on the measured q, qdot.

Joint order is the actuator order: per leg (RF, RH, LF, LH) the hip, then the knee's transmission arm.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from laelaps_dmc.control import kinematics
from laelaps_dmc.control.planner import TrotPlanner
from laelaps_dmc.control.legs import ACTUATOR_JOINT_TYPES, LEGS

#: Action bounds per leg (x0, y0, a) [m] (eq. 10): the ellipse centre stays under the hip within +-0.10 m and
#: between 0.58 m and 0.45 m below it; a <= 0.10 m. Toe targets beyond the IK annulus (0.444..0.598 m from the hip)
#: are projected onto it.
ACTION_LOWER_PER_LEG = np.array([-0.10, -0.58, 0.0])
ACTION_UPPER_PER_LEG = np.array([0.10, -0.45, 0.10])
ACTION_LOWER = np.tile(ACTION_LOWER_PER_LEG, 4)
ACTION_UPPER = np.tile(ACTION_UPPER_PER_LEG, 4)
#: The constant trotting action of `Trot.nominal_action` (x0, y0, a) per leg [m]: a robust trot (each diagonal pair
#: shares contact state >= 82 % of t in (1, 5] s, goal reached from seeds 0-9; BUILD_NOTES "Nominal action").
NOMINAL_LEG_ACTION = np.array([-0.08, -0.54, 0.07])
#: The stance the episode starts from (the `home` keyframe of assets/scene.xml): the planner's t = 0 targets of
#: this action, toes 2 mm above the ground. Fixed, so that a new nominal action does not move the initial state.
HOME_LEG_ACTION = np.array([-0.04, -0.52, 0.06])
ACTION_NAMES = tuple(f"{leg}/{p}" for leg in LEGS for p in ("x0", "y0", "a"))

#: PV gains (hip, knee) at 500 Hz: stiffness [N m / rad] and damping [N m s / rad] (BUILD_NOTES.md, the gain table).
DEFAULT_KP = (2000.0, 2000.0)
DEFAULT_KV = (40.0, 60.0)

#: The PV gains as actions (task trot_energy_gains, the paper's future work): (Kp, Kv) of the hips, then of the
#: knees, appended to the eq. (10) action.
GAIN_NAMES = ("hip/kp", "hip/kv", "knee/kp", "knee/kv")
#: Gain bounds [N m/rad, N m s/rad, N m/rad, N m s/rad]: at every corner of this box (and 12 points inside) the
#: nominal trot ran 10 s without a fall, toe tracking RMS <= 13.6 mm and max <= 41 mm over t in (1, 10] s
#: (BUILD_NOTES.md, "Beyond the paper", the gain box). Outside it: hip Kv 5 at Kp 5000 and knee Kv 20 at Kp 3000
#: oscillate (max error > 100 mm); knee Kp 300 tracks at 20-36 mm RMS.
GAIN_LOWER = np.array([600.0, 20.0, 600.0, 60.0])
GAIN_UPPER = np.array([5000.0, 120.0, 5000.0, 180.0])
#: With `phase_gains` (task argument) a second set for a leg in its swing phase follows `GAIN_NAMES` (those then act
#: in stance), within the same box.
SWING_GAIN_NAMES = ("hip/kp_swing", "hip/kv_swing", "knee/kp_swing", "knee/kv_swing")
GAIN_ACTION_NAMES = ACTION_NAMES + GAIN_NAMES
GAIN_ACTION_LOWER = np.concatenate([ACTION_LOWER, GAIN_LOWER])
GAIN_ACTION_UPPER = np.concatenate([ACTION_UPPER, GAIN_UPPER])

#: Legs that share one (x0, y0, a), by the indices of `LEGS` (task argument `leg_groups`; `tune_gait --space`
#: searches the same groupings): "leg" is eq. (10), one triple per leg; "diagonal" one per trot pair (RF with LH
#: at phase 0, RH with LF half a step later, as the planner pairs them); "same" one for all four legs.
LEG_GROUPS = {"leg": ((0,), (1,), (2,), (3,)), "diagonal": ((0, 3), (1, 2)), "same": ((0, 1, 2, 3),)}


def leg_groups(name: str):
    """The leg index groups of a `LEG_GROUPS` name; ValueError naming the bad one and the valid ones."""
    if name not in LEG_GROUPS:
        raise ValueError(f"leg_groups={name!r} must be one of {list(LEG_GROUPS)}")
    return LEG_GROUPS[name]


def group_layout(groups):
    """(lower, upper, names) of the gait part of an action whose legs share one (x0, y0, a) per group."""
    names = tuple(f"{'+'.join(LEGS[i] for i in g)}/{p}" for g in groups for p in ("x0", "y0", "a"))
    return np.tile(ACTION_LOWER_PER_LEG, len(groups)), np.tile(ACTION_UPPER_PER_LEG, len(groups)), names


def expand_groups(gait, groups) -> np.ndarray:
    """The eq. (10) action (12,) in `LEGS` order from one (x0, y0, a) per group (3 * len(groups),)."""
    gait = np.asarray(gait, float).reshape(len(groups), 3)
    action = np.empty((4, 3))
    for group, values in zip(groups, gait):
        action[list(group)] = values
    return action.ravel()


def reduce_to_groups(action, groups) -> np.ndarray:
    """The (x0, y0, a) of each group's first leg from an eq. (10) action (12,): the inverse of `expand_groups` on
    actions whose legs agree within each group."""
    action = np.asarray(action, float).reshape(4, 3)
    return np.concatenate([action[g[0]] for g in groups])


def validate_action(action, lower=ACTION_LOWER, upper=ACTION_UPPER, names=ACTION_NAMES) -> np.ndarray:
    """Checks shape (len(names),) and finiteness (naming the bad entries) and clips to [lower, upper].

    The default is the eq. (10) action (12,); `GAIN_ACTION_*` describe the 16-number action with the PV gains.
    """
    action = np.asarray(action, dtype=float)
    n = len(names)
    if action.shape != (n,):
        layout = (f"(x0, y0, a) for each of {LEGS}" + (", then " + ", ".join(names[12:]) if n > 12 else "")
                  if names[:12] == ACTION_NAMES else ", ".join(names))
        raise ValueError(f"action has shape {action.shape}; expected ({n},): {layout}")
    bad = ~np.isfinite(action)
    if bad.any():
        entries = ", ".join(f"{names[i]}={action[i]}" for i in np.flatnonzero(bad))
        raise ValueError(f"action has non-finite entries: {entries}")
    return np.clip(action, lower, upper)


def per_actuator(hip_knee) -> np.ndarray:
    """A (hip, knee) pair spread over the 8 actuators (scalars apply to both; 8 values pass through)."""
    values = np.asarray(hip_knee, float)
    if values.shape == (len(ACTUATOR_JOINT_TYPES),):
        return values.copy()
    pair = np.broadcast_to(values, (2,))
    return np.array([pair[0] if jt == "hip" else pair[1] for jt in ACTUATOR_JOINT_TYPES])


def pv_torque(q_des, qdot_des, q, qdot, kp, kv, torque_limit, out: Optional[np.ndarray] = None,
              lower_limit=None) -> np.ndarray:
    """The PV joint law tau = Kp (q_des - q) + Kv (qdot_des - qdot), saturated at +-`torque_limit` [N m].

    All arguments broadcast (per joint); `out` receives the result when given, and `lower_limit` (-torque_limit,
    precomputed) spares the negation, so that a 500 Hz caller allocates nothing.
    """
    if out is None:
        out = np.empty(np.broadcast(q_des, qdot_des, q, qdot, kp, kv).shape)
    tau = np.multiply(kp, np.subtract(q_des, q), out=out)
    tau += kv * (qdot_des - qdot)
    # np.maximum / np.minimum: np.clip costs several microseconds on 8-vectors, 250 times per agent step.
    np.maximum(tau, -torque_limit if lower_limit is None else lower_limit, out=tau)
    np.minimum(tau, torque_limit, out=tau)
    return tau


def _tick_gains(swing, kp, kv, kp_swing, kv_swing):
    """(kp, kv) per tick and actuator, (n_ticks, 8), for the legs' phases `swing` (n_ticks, 4): the swing set on a
    leg in swing where there is one (read-only views of the one set otherwise)."""
    if kp_swing is None:
        return np.broadcast_to(kp, swing.shape[:1] + (8,)), np.broadcast_to(kv, swing.shape[:1] + (8,))
    in_swing = np.repeat(swing, 2, axis=1)  # actuator order: hip, knee of RF, RH, LF, LH
    return np.where(in_swing, kp_swing, kp), np.where(in_swing, kv_swing, kv)


def _same_gains(a, b) -> bool:
    """Whether two optional gain arrays are equal (both None counts as equal)."""
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


def _checked_gains(kp, kv):
    """(kp, kv) per actuator (8,), refused unless finite with kp > 0 and kv >= 0."""
    kp, kv = per_actuator(kp), per_actuator(kv)
    if not (np.all(np.isfinite(kp)) and np.all(kp > 0) and np.all(np.isfinite(kv)) and np.all(kv >= 0)):
        raise ValueError(f"PV gains kp={kp[:2].tolist()} must be > 0 and kv={kv[:2].tolist()} >= 0 (hip, knee)")
    return kp, kv


@dataclasses.dataclass
class StepTargets:
    """Joint targets of one agent step, one row per 500 Hz tick.

    Attributes:
      q_des: (n_ticks, 8) joint angle targets [rad].
      qdot_des: (n_ticks, 8) joint velocity targets [rad/s].
      ik_clipped: toe targets projected onto the workspace in this step (count over ticks and legs).
      kp, kv: (n_ticks, 8) per-tick PV gains while a new action's gains take over from the last one's or with
        swing-phase gains (`TrotController.set_gains`), or None when the controller's gains hold for the whole step.
    """

    q_des: np.ndarray
    qdot_des: np.ndarray
    ik_clipped: int
    kp: Optional[np.ndarray] = None
    kv: Optional[np.ndarray] = None


def smoothstep(u):
    """3u^2 - 2u^3 on u clipped to [0, 1], and its derivative d/du: 0 at both ends, so a blend that follows it
    starts and ends with the velocities of the curves it joins."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)


class TrotController:
    """Planner (eqs. 3-5), inverse kinematics and the 500 Hz PV law for the 8 actuated joints.

    Args:
      planner: the half-ellipse trot planner (T_sw, T_st, b, dir_leg).
      kp, kv: PV stiffness [N m/rad] and damping [N m s/rad], (hip, knee) pairs or scalars.
      torque_limit: (8,) actuator torque limits [N m] in actuator order.
      pv_timestep: period of the PV law [s] (2 ms).
      ticks_per_step: PV ticks per agent step (250).
      blend_ticks: ticks over which a step's new action takes over from the last step's (0: at once). Over them
        the toe targets are (1 - s) p_last(t) + s p_new(t), with s a smoothstep in time and p_last the last
        action's half-ellipse continued into this step (their velocities with the ds/dt term), and the gains move
        the same way; so the set-points stay continuous across the step change. `reset` starts an episode.
    """

    def __init__(self, planner: TrotPlanner, kp, kv, torque_limit, pv_timestep: float, ticks_per_step: int,
                 blend_ticks: int = 0):
        self.planner = planner
        self.set_gains(kp, kv)
        self.torque_limit = np.asarray(torque_limit, float)
        self._lower_limit = -self.torque_limit
        self.pv_timestep = float(pv_timestep)
        self.ticks_per_step = int(ticks_per_step)
        if not 0 <= int(blend_ticks) <= self.ticks_per_step:
            raise ValueError(f"blend_ticks={blend_ticks!r} must be in [0, ticks_per_step={self.ticks_per_step}]")
        self.blend_ticks = int(blend_ticks)
        self._tau = np.zeros(8)
        self.reset()

    def reset(self) -> None:
        """Forgets the last step: the next `plan` acts its action at once (an episode's start)."""
        self._last = None  # (action (12,), kp (8,), kv (8,), kp_swing, kv_swing) of the last planned step

    def set_gains(self, kp, kv, kp_swing=None, kv_swing=None) -> None:
        """Sets the PV stiffness [N m/rad] and damping [N m s/rad] from now on: (hip, knee) pairs, scalars or one
        value per actuator (8,). With `kp_swing`, `kv_swing` a leg in its swing phase (eq. 4) uses those and a leg in
        stance (eq. 5) `kp`, `kv` (gain scheduling by phase); without them one set holds in both phases."""
        kp, kv = _checked_gains(kp, kv)
        if (kp_swing is None) != (kv_swing is None):
            raise ValueError("swing-phase gains need both kp_swing and kv_swing (or neither)")
        swing = None if kp_swing is None else _checked_gains(kp_swing, kv_swing)
        self.kp, self.kv = kp, kv
        self.kp_swing, self.kv_swing = swing if swing is not None else (None, None)


    @property
    def gains(self):
        """The PV gains in use, (kp_hip, kv_hip, kp_knee, kv_knee) [N m/rad, N m s/rad, N m/rad, N m s/rad] (of the
        first leg, RF, when they differ per actuator)."""
        return float(self.kp[0]), float(self.kv[0]), float(self.kp[1]), float(self.kv[1])

    def home_pose(self, action=HOME_LEG_ACTION):
        """(q_hip, q_arm, toe_y) per leg at planner time 0 for a per-leg (x0, y0, a) `action` [rad, rad, m]."""
        x0, y0, a = np.broadcast_to(np.asarray(action, float).reshape(-1, 3), (4, 3)).T
        toe_x, toe_y, _, _, _ = self.planner.toe_targets(0.0, x0, y0, a)
        q_hip, q_arm, _ = kinematics.inverse(toe_x, toe_y)
        return q_hip, q_arm, toe_y

    def plan(self, tick_count: int, action) -> StepTargets:
        """Joint targets for the `ticks_per_step` ticks starting at tick `tick_count` of the episode.

        `action` is the validated (12,) action; planner time t = tick * pv_timestep [s]. The gains to take over
        are those set (`set_gains`) before this call.
        """
        action = np.asarray(action, float)
        x0, y0, a = action.reshape(4, 3).T
        t = (tick_count + np.arange(self.ticks_per_step)) * self.pv_timestep
        tx, ty, txd, tyd, swing = self.planner.toe_targets(t, x0, y0, a)
        gains = (self.kp, self.kv, self.kp_swing, self.kv_swing)
        last, self._last = self._last, (action.copy(),) + tuple(None if g is None else g.copy() for g in gains)
        blend = self.blend_ticks > 0 and last is not None and not (
            np.array_equal(last[0], action) and all(_same_gains(g, h) for g, h in zip(last[1:], gains)))
        # Per-tick gains where they change within the step: swing-phase gains, or a blend (below).
        new_kp, new_kv = _tick_gains(swing, *gains)
        kp, kv = (new_kp, new_kv) if self.kp_swing is not None else (None, None)
        if blend:  # a constant action skips this, so its trajectory is bit-for-bit the unblended one
            s, ds_du = smoothstep(np.arange(self.ticks_per_step) / self.blend_ticks)
            s_dot = (ds_du / (self.blend_ticks * self.pv_timestep))[:, None]
            s = s[:, None]
            lx0, ly0, la = last[0].reshape(4, 3).T
            ox, oy, oxd, oyd, _ = self.planner.toe_targets(t, lx0, ly0, la)
            txd = (1 - s) * oxd + s * txd + s_dot * (tx - ox)
            tyd = (1 - s) * oyd + s * tyd + s_dot * (ty - oy)
            tx, ty = (1 - s) * ox + s * tx, (1 - s) * oy + s * ty
            last_kp, last_kv = _tick_gains(swing, *last[1:])
            kp, kv = (1 - s) * last_kp + s * new_kp, (1 - s) * last_kv + s * new_kv
        q_hip, q_arm, clipped = kinematics.inverse(tx, ty)
        # A projected target moves radially: drop the radial part of its velocity so it cannot fight the projection.
        if clipped.any():
            r = np.hypot(tx, ty)
            radial = (txd * tx + tyd * ty) / r**2
            txd = np.where(clipped, txd - radial * tx, txd)
            tyd = np.where(clipped, tyd - radial * ty, tyd)
        qd_hip, qd_arm = kinematics.joint_velocities(q_hip, q_arm, txd, tyd)
        n = self.ticks_per_step
        q_des, qdot_des = np.zeros((n, 8)), np.zeros((n, 8))
        q_des[:, 0::2], q_des[:, 1::2] = q_hip, q_arm
        qdot_des[:, 0::2], qdot_des[:, 1::2] = qd_hip, qd_arm
        return StepTargets(q_des=q_des, qdot_des=qdot_des, ik_clipped=int(clipped.sum()), kp=kp, kv=kv)

    def torque(self, targets: StepTargets, tick: int, q, qdot) -> np.ndarray:
        """The PV torque [N m] of tick `tick` of the step for measured q [rad], qdot [rad/s].

        Returns an internal buffer, overwritten by the next call: copy it to keep it.
        """
        kp, kv = (self.kp, self.kv) if targets.kp is None else (targets.kp[tick], targets.kv[tick])
        return pv_torque(targets.q_des[tick], targets.qdot_des[tick], q, qdot, kp, kv, self.torque_limit,
                         out=self._tau, lower_limit=self._lower_limit)
