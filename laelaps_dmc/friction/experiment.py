"""The constant-velocity friction experiment of paper section 2.2, run on the MuJoCo model (`simulate_experiment`).

On the `stand.TestStand` the driven joint moves back and forth across its free travel on trapezoidal-velocity
passes (`Trapezoid`), once each way at each speed. In the constant-velocity part of each pass the recorded torque is
averaged over short windows; each window is one sample, like one multimeter reading of the paper, and is written as
the CSV of `friction.measurements` would hold it: current = torque / (K_T n) (inverse of eq. 1) and voltage
V = R i + K_T n qdot. So the chain CSV -> fit (eq. 2) -> model can be checked against the model's own f1, f2.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence

import numpy as np

from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc.env.robot import LEGS
from laelaps_dmc.friction.measurements import Samples, torque_to_current
from laelaps_dmc.friction.stand import HOLD_ARM_FOR_HIP, HOLD_HIP_FOR_KNEE, SIM_TIMESTEP, TestStand

#: Default constant-velocity sweep [rad/s] (each run in both directions). The top speeds stay below the no-load
#: speeds at 48 V (hip about 11 rad/s, knee about 5 rad/s with the default K_T and n).
DEFAULT_SIM_VELOCITIES = (0.2, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
#: Holds [s] before the first pass (the pose settles) and after each pass (the joint comes to rest).
INITIAL_HOLD = 0.2
PASS_HOLD = 0.05


@dataclasses.dataclass
class SimulatedExperiment:
    """Output of `simulate_experiment`."""

    samples: Samples          # CSV content: velocity, current = torque / (K_T n), voltage = R i + K_T n qdot
    torque: np.ndarray        # measured friction torque per sample [N m]
    raw_torque: np.ndarray    # the actuator torque alone (no bias correction) per sample [N m]
    friction_force: np.ndarray  # MuJoCo's frictionloss constraint force on the joint, per sample [N m]
    velocity_std: np.ndarray  # velocity standard deviation within each sample's window [rad/s]
    model_f1: float
    model_f2: float
    info: dict


@dataclasses.dataclass(frozen=True)
class Trapezoid:
    """A rest-to-rest move over `distance` [rad] at cruise `speed` [rad/s], ramps of `acceleration` [rad/s^2]."""

    distance: float
    speed: float
    acceleration: float

    def __post_init__(self):
        if self.acceleration * self.t_ramp**2 > self.distance:  # too fast for a cruise phase within the travel
            raise ValueError(f"speed {self.speed} rad/s cannot reach a constant-velocity phase over the "
                             f"{self.distance:.2f} rad travel with acceleration {self.acceleration} rad/s^2")

    @property
    def t_ramp(self) -> float:
        """Duration of each ramp [s]."""
        return self.speed / self.acceleration

    @property
    def t_cruise(self) -> float:
        """Duration of the constant-velocity phase [s]."""
        return (self.distance - self.acceleration * self.t_ramp**2) / self.speed

    @property
    def duration(self) -> float:
        """Whole move [s]."""
        return 2 * self.t_ramp + self.t_cruise

    def at(self, t: float):
        """(travel [rad], velocity [rad/s], acceleration [rad/s^2]) at time `t` [s] since the start."""
        acc, t_ramp, t_cruise = self.acceleration, self.t_ramp, self.t_cruise
        if t < t_ramp:
            return 0.5 * acc * t**2, acc * t, acc
        if t < t_ramp + t_cruise:
            return 0.5 * acc * t_ramp**2 + self.speed * (t - t_ramp), self.speed, 0.0
        tr = max(min(self.duration - t, t_ramp), 0.0)
        return self.distance - 0.5 * acc * tr**2, acc * tr, (-acc if tr else 0.0)


def sample_pass(stand: TestStand, q_start: float, q_end: float, speed: float, acceleration: float, window: float,
                settle_time: float, max_windows: int) -> list:
    """Drives `stand` from `q_start` to `q_end` [rad] on a `Trapezoid` at cruise `speed` [rad/s].

    Returns the recorded windows, each a (steps, 4) array of `TestStand.step` records: at most `max_windows` of
    `window` [s], spread evenly over the cruise phase after `settle_time` [s].
    """
    dt = stand.timestep
    sign = 1.0 if q_end > q_start else -1.0
    move = Trapezoid(abs(q_end - q_start), speed, acceleration)
    n_window = max(1, int(round(window / dt)))
    first = int(math.ceil((move.t_ramp + settle_time) / dt))
    last = int(math.floor((move.t_ramp + move.t_cruise) / dt))
    n_avail = (last - first) // n_window
    if n_avail < 1:
        raise ValueError(f"speed {speed} rad/s leaves no {window} s window of constant velocity after "
                         f"{settle_time} s settling over the {move.distance:.2f} rad travel; lower the speed")
    picks = np.unique(np.linspace(0, n_avail - 1, min(n_avail, max_windows)).round().astype(int))
    starts = set(int(first + p * n_window) for p in picks)
    windows, current = [], None
    for i in range(int(math.ceil(move.duration / dt))):
        s, v, a = move.at((i + 1) * dt)
        if i in starts:
            current = []
        record = stand.step(q_start + sign * s, sign * v, sign * a, record=current is not None)
        if current is not None:
            current.append(record)
            if len(current) == n_window:
                windows.append(np.asarray(current))
                current = None
    return windows


def simulate_experiment(joint: str, drivetrain: drivetrain_lib.DrivetrainSpec = None, leg: str = "RF",
                        velocities: Sequence[float] = DEFAULT_SIM_VELOCITIES, gravity: bool = False,
                        bias_correction: bool = True, timestep: float = SIM_TIMESTEP, window: float = 0.02,
                        max_windows_per_pass: int = 6, acceleration: float = 60.0, natural_frequency: float = 120.0,
                        settle_time: float = 0.1, max_travel: Optional[float] = None) -> SimulatedExperiment:
    """The constant-velocity friction experiment on the MuJoCo model of Laelaps II.

    On the `TestStand` (robot hung in the air, the other joints held) the driven joint (`joint` of `leg`) tracks a
    trapezoidal-velocity trajectory back and forth across its free travel at each speed of `velocities`, once in each
    direction. In the constant-velocity part of each pass (after `settle_time`), the torque is averaged over windows
    of `window` seconds; each window is one CSV sample, like one multimeter reading of the paper.

    Only friction should load the joint at constant velocity. Gravity is off by default (it is the one large
    non-friction load, and configuration-dependent); with `bias_correction` the model's remaining known
    non-friction generalized forces on the driven dof are also removed from the actuator torque: qfrc_bias
    (Coriolis / centrifugal, and gravity if on), joint springs, and the constraint forces other than the joint's own
    frictionloss row (the knee-loop `connect` equality, any joint limit). The inertia term M qacc is not removed; it
    averages to about zero at constant velocity, as on the real test stand.

    Args:
      joint: "hip" or "knee" (the knee unit drives the transmission-arm joint `<leg>_knee_motor`).
      drivetrain: drivetrain of the simulated model (its f1, f2 are what the fit should recover).
      leg: which leg's joint is driven.
      velocities: constant speeds [rad/s] (> 0); each is run in both directions.
      gravity: keep gravity on (then `bias_correction` should be on too).
      bias_correction: subtract the model's known non-friction loads (above).
      timestep: physics step [s] (the scene's 0.2 ms by default).
      window: averaging window per sample [s].
      max_windows_per_pass: at most this many samples per pass (evenly spread over its constant-velocity part).
      acceleration: ramp acceleration of the trapezoidal passes [rad/s^2].
      natural_frequency: bandwidth of the PV loops [rad/s]; gains kp = J w^2, kv = 2 J w with J the joint armature.
      settle_time: time skipped after the ramp before sampling [s].
      max_travel: shorten the sweep to this travel [rad] about the middle of the free range (slow-speed probes).
    """
    if joint not in drivetrain_lib.JOINT_TYPES:
        raise ValueError(f"unknown joint {joint!r}; expected one of {drivetrain_lib.JOINT_TYPES}")
    if leg not in LEGS:
        raise ValueError(f"unknown leg {leg!r}; expected one of {LEGS}")
    velocities = [float(v) for v in velocities]
    if not velocities or any(not (math.isfinite(v) and v > 0) for v in velocities):
        raise ValueError(f"velocities={velocities!r} must be positive speeds [rad/s]")
    dt = drivetrain_lib.load_drivetrain(drivetrain)
    stand = TestStand(joint, leg, dt, timestep, gravity, natural_frequency, max_travel)
    windows = []
    q_now = stand.lo
    stand.hold(INITIAL_HOLD, q_now)
    for speed in velocities:
        for target in (stand.hi, stand.lo):
            windows += sample_pass(stand, q_now, target, speed, acceleration, window, settle_time,
                                   max_windows_per_pass)
            q_now = target
            stand.hold(PASS_HOLD, q_now)
    info = dict(joint=joint, leg=leg, joint_name=stand.driven.full_identifier, velocities=velocities,
                gravity=gravity, bias_correction=bias_correction, timestep=timestep, window=window,
                travel=(stand.lo, stand.hi),
                held=(("arm", HOLD_ARM_FOR_HIP) if joint == "hip" else ("hip", HOLD_HIP_FOR_KNEE)),
                sim_time=float(stand.physics.data.time))
    return _experiment(windows, dt.unit(joint), bias_correction, info)


def _experiment(windows: Sequence[np.ndarray], unit: drivetrain_lib.ActuationUnit, bias_correction: bool,
                info: dict) -> SimulatedExperiment:
    """One sample per window (means of the `TestStand.step` records), converted to the CSV's current (inverse of
    eq. 1) and voltage (steady-state DC motor, V = R i + K_T n qdot [V])."""
    # Record columns: qdot, actuator torque, bias-corrected torque, frictionloss force.
    records = np.array([[w[:, c].mean() for c in range(4)] for w in windows])
    velocity, raw = records[:, 0], records[:, 1]
    torque = records[:, 2] if bias_correction else raw.copy()
    current = torque_to_current(torque, unit)
    voltage = unit.winding_resistance * current + unit.torque_constant * unit.ratio * velocity
    return SimulatedExperiment(samples=Samples(velocity, current, voltage), torque=torque, raw_torque=raw,
                               friction_force=records[:, 3],
                               velocity_std=np.array([w[:, 0].std() for w in windows]),
                               model_f1=unit.viscous_friction, model_f2=unit.coulomb_friction, info=info)
