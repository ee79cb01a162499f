"""The half-ellipse toe trajectory planner of Laelaps II (paper section 2.3, eqs. 3-5).

Coordinates are the leg's operational space: the toe position (x, y) relative to the hip axis, x forward, y up,
in metres (see `laelaps_dmc.control.kinematics`). Times are in seconds.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from laelaps_dmc.control.legs import LEGS

#: The trot: RF and LH share a phase; RH and LF are half a step period away (paper section 3.2).
TROT_PHASE_FRACTIONS = {"RF": 0.0, "RH": 0.5, "LF": 0.5, "LH": 0.0}

#: Swing profiles: "ellipse" is eq. (4) as the paper writes it; "speed_matched" adds to its x a cubic that starts
#: and ends at the stance's velocity (`TrotPlanner.swing_profile`).
SWING_PROFILES = ("ellipse", "speed_matched")


@dataclasses.dataclass(frozen=True)
class TrotPlanner:
    """Per-leg half-ellipse toe trajectories with the trot's phase offsets.

    Attributes:
      T_sw: swing period [s].
      T_st: stance period [s].
      b: vertical ellipse radius, the toe clearance [m] (fixed; paper 3.2: 0.04 m).
      dir_leg: 0 forward, 1 backward (eqs. 4-5).
      swing_profile: "ellipse" (eq. 4, the paper's) or "speed_matched". Eq. (4)'s toe is at rest at liftoff
        and touchdown while eq. (5)'s stance moves it at -V_st, so the velocity target steps by V_st at both
        ends of the swing and the PV law adds Kv times that step to the torque: at liftoff it is what drives
        the hips to their torque limit (BUILD_NOTES, "Where the hips hit their limit"). "speed_matched" adds
        h(u) = v_st T_sw u (1 - u) (1 - 2u), u = t_traj / T_sw, to the swing's x: h is 0 at both ends (the same
        liftoff and touchdown points, the same clearance b) and its rate is v_st there, so the toe leaves and
        meets the ground at the stance's velocity (ground speed matching, as legged robots' swing planners do;
        Raibert, Legged Robots That Balance, 1986, ch. 2). Off the paper: the toe first moves on backward by up
        to 0.096 v_st T_sw (1.3 cm at a = 0.07 m) before it swings forward.
    """

    T_sw: float = 0.5
    T_st: float = 0.5
    b: float = 0.04
    dir_leg: int = 0
    swing_profile: str = "ellipse"

    def __post_init__(self):
        for name in ("T_sw", "T_st"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name}={value!r} must be a finite period > 0 s")
        if not np.isfinite(self.b) or self.b < 0:
            raise ValueError(f"b={self.b!r} must be a finite radius >= 0 m")
        if self.dir_leg not in (0, 1):
            raise ValueError(f"dir_leg={self.dir_leg!r} must be 0 (forward) or 1 (backward)")
        if self.swing_profile not in SWING_PROFILES:
            raise ValueError(f"swing_profile={self.swing_profile!r} must be one of {list(SWING_PROFILES)}")

    @property
    def T_step(self) -> float:
        """Step period T_step = T_sw + T_st [s] (eq. 3)."""
        return self.T_sw + self.T_st

    @property
    def phase_offsets(self) -> np.ndarray:
        """dt_phase per leg [s], in `LEGS` order."""
        return np.array([TROT_PHASE_FRACTIONS[leg] * self.T_step for leg in LEGS])

    def t_traj(self, t) -> np.ndarray:
        """Eq. (3): t_traj = (t + dt_phase) mod T_step, shape (..., 4)."""
        return np.mod(np.asarray(t, float)[..., None] + self.phase_offsets, self.T_step)

    def toe_targets(self, t, x0, y0, a):
        """Toe targets and their time derivatives for all four legs.

        Args:
          t: time(s) [s], any shape S.
          x0, y0, a: per-leg ellipse centre and horizontal radius [m], shape (4,) in `LEGS` order.

        Returns:
          (x, y, xdot, ydot, swing): arrays of shape S + (4,); `swing` is True in the swing phase.
        """
        x0, y0, a = (np.broadcast_to(np.asarray(v, float), (4,)) for v in (x0, y0, a))
        tt = self.t_traj(t)
        swing = tt < self.T_sw
        sign = 1.0 - 2.0 * self.dir_leg
        # Swing, eq. (4): theta runs from pi to 0, so the toe goes from x0 - a to x0 + a (dir_leg = 0).
        theta = 0.5 * np.pi * (np.cos(np.pi * tt / self.T_sw) + 1.0)
        theta_dot = -0.5 * np.pi * (np.pi / self.T_sw) * np.sin(np.pi * tt / self.T_sw)
        x_sw = x0 + a * np.cos(theta + self.dir_leg * np.pi)
        y_sw = y0 + self.b * np.sin(theta)
        xdot_sw = -a * np.sin(theta + self.dir_leg * np.pi) * theta_dot
        ydot_sw = self.b * np.cos(theta) * theta_dot
        # Stance, eq. (5): straight line back at V_st = 2a / T_st.
        v_st = 2.0 * a / self.T_st
        x_st = x0 + sign * (a - (tt - self.T_sw) * v_st)
        xdot_st = -sign * v_st * np.ones_like(tt)
        if self.swing_profile == "speed_matched":  # the cubic of the class docstring, at the stance's velocity
            u = tt / self.T_sw
            x_sw = x_sw + xdot_st * self.T_sw * u * (1.0 - u) * (1.0 - 2.0 * u)
            xdot_sw = xdot_sw + xdot_st * (1.0 - 6.0 * u + 6.0 * u * u)
        x = np.where(swing, x_sw, x_st)
        y = np.where(swing, y_sw, y0)
        xdot = np.where(swing, xdot_sw, xdot_st)
        ydot = np.where(swing, ydot_sw, 0.0)
        return x, y, xdot, ydot, swing
