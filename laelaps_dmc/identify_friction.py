"""Drivetrain friction identification (paper section 2.2, eqs. 1-2): constant-velocity samples -> f1, f2 -> model.

The paper ran each actuation unit at constant velocities (0-48 V at the motor terminals), measured the motor current
and the joint velocity, converted the current to output torque with

    T = K_T i_m n                                   (1)

and fitted the friction model

    tau_i = f1 qdot_i + f2 sign(qdot_i)             (2)

by linear least squares on both directions of motion (Fig. 2). This module does the same from a CSV file, writes the
identified drivetrain as JSON that `Laelaps(drivetrain=...)` / `suite.load(..., task_kwargs={"drivetrain": ...})`
accept, and runs the same experiment on the MuJoCo model (`simulate_experiment`) so that the chain
CSV -> fit -> model can be checked against the model's own f1, f2.

    python -m laelaps_dmc.identify_friction DATA.csv --joint hip --plot hip.png --output params.json
    python -m laelaps_dmc.identify_friction --simulate --joint knee --output_csv knee_sim.csv --plot knee.png

CSV format (see `CSV_HELP`): a header row with `joint_velocity` [rad/s] and `motor_current` [A], optionally
`voltage` [V]; other columns are ignored; blank lines and lines starting with `#` are skipped.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import re
import sys
from typing import Iterable, Optional, Sequence

import numpy as np

from laelaps_dmc import drivetrain as drivetrain_lib

VELOCITY_COLUMN = "joint_velocity"
CURRENT_COLUMN = "motor_current"
VOLTAGE_COLUMN = "voltage"
REQUIRED_COLUMNS = (VELOCITY_COLUMN, CURRENT_COLUMN)

#: Samples with |qdot| <= this [rad/s] are excluded from the fit by default: near zero velocity the joint sticks
#: and eq. (2) (a pure sign function) does not describe the breakaway region.
DEFAULT_VELOCITY_BAND = 0.05
#: Eq. (2) has two unknowns; each direction of motion needs at least this many samples.
MIN_SAMPLES_PER_DIRECTION = 3

CSV_HELP = f"""\
CSV columns (header row required, names case-insensitive, an optional unit suffix such as
"joint_velocity [rad/s]" is allowed, extra columns are ignored, blank lines and lines starting
with '#' are skipped):
  {VELOCITY_COLUMN:15s} joint (output-shaft) angular velocity [rad/s], signed; both directions needed
  {CURRENT_COLUMN:15s} motor current i_m [A], signed like the torque (positive current drives
                  positive velocity); use --abs_current if the meter logged magnitudes only
  {VOLTAGE_COLUMN:15s} (optional) motor terminal voltage [V]; carried along for the plot/records only
The current is converted to joint torque with T = K_T i_m n (eq. 1), K_T and n = gearbox x belt
from the drivetrain table of the chosen --joint (package defaults or --drivetrain JSON)."""


class FrictionDataError(ValueError):
    """The measurement data cannot be used for the fit; the message names the problem."""


# --------------------------------------------------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class Samples:
    """Constant-velocity samples of one actuation unit."""

    velocity: np.ndarray                  # joint velocity [rad/s]
    current: np.ndarray                   # motor current [A]
    voltage: Optional[np.ndarray] = None  # motor terminal voltage [V], if recorded

    def __post_init__(self):
        self.velocity = np.asarray(self.velocity, dtype=float).reshape(-1)
        self.current = np.asarray(self.current, dtype=float).reshape(-1)
        if self.voltage is not None:
            self.voltage = np.asarray(self.voltage, dtype=float).reshape(-1)
        lengths = {len(self.velocity), len(self.current)} | ({len(self.voltage)} if self.voltage is not None else set())
        if len(lengths) != 1:
            raise FrictionDataError(f"velocity, current (and voltage) must have equal lengths, got {sorted(lengths)}")

    def __len__(self):
        return len(self.velocity)


def _column_key(name: str) -> str:
    """'Joint_Velocity [rad/s]' -> 'joint_velocity'."""
    return re.sub(r"\s*[\[(].*$", "", name.strip().lstrip("\ufeff")).strip().lower()


def read_csv(path: str, abs_current: bool = False) -> Samples:
    """Reads and validates a CSV of constant-velocity samples (format: `CSV_HELP`).

    Args:
      path: CSV file.
      abs_current: the current column holds magnitudes; its sign is taken from the velocity.

    Raises:
      FrictionDataError: missing file or columns, ragged rows, empty / non-numeric / non-finite cells, no data.
    """
    if not os.path.isfile(path):
        raise FrictionDataError(f"{path}: file does not exist")
    with open(path, newline="") as f:
        rows = [(lineno, row) for lineno, row in enumerate(csv.reader(f), start=1)
                if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")]
    if not rows:
        raise FrictionDataError(f"{path}: no header row (expected columns {list(REQUIRED_COLUMNS)})")
    header_line, header = rows[0]
    keys = [_column_key(c) for c in header]
    missing = [c for c in REQUIRED_COLUMNS if c not in keys]
    if missing:
        raise FrictionDataError(
            f"{path}: missing required column(s) {missing} in the header on line {header_line} "
            f"(found {[c.strip() for c in header]}); expected {VELOCITY_COLUMN} [rad/s], {CURRENT_COLUMN} [A] "
            f"and optionally {VOLTAGE_COLUMN} [V]")
    duplicated = sorted({k for k in keys if keys.count(k) > 1 and k in REQUIRED_COLUMNS + (VOLTAGE_COLUMN,)})
    if duplicated:
        raise FrictionDataError(f"{path}: column(s) {duplicated} appear more than once in the header")
    wanted = [c for c in REQUIRED_COLUMNS + (VOLTAGE_COLUMN,) if c in keys]
    index = {c: keys.index(c) for c in wanted}
    values = {c: [] for c in wanted}
    for lineno, row in rows[1:]:
        if len(row) != len(header):
            raise FrictionDataError(f"{path} line {lineno}: {len(row)} field(s), the header has {len(header)}")
        for c in wanted:
            cell = row[index[c]].strip()
            if not cell:
                raise FrictionDataError(f"{path} line {lineno}, column {c!r}: empty cell")
            try:
                value = float(cell)
            except ValueError:
                raise FrictionDataError(f"{path} line {lineno}, column {c!r}: {cell!r} is not a number") from None
            if not math.isfinite(value):
                raise FrictionDataError(f"{path} line {lineno}, column {c!r}: {cell!r} is not a finite number")
            values[c].append(value)
    if not values[VELOCITY_COLUMN]:
        raise FrictionDataError(f"{path}: header but no data rows")
    velocity = np.array(values[VELOCITY_COLUMN])
    current = np.array(values[CURRENT_COLUMN])
    if abs_current:
        current = np.abs(current) * np.sign(velocity)
    voltage = np.array(values[VOLTAGE_COLUMN]) if VOLTAGE_COLUMN in values else None
    return Samples(velocity, current, voltage)


def write_csv(path: str, samples: Samples, comments: Iterable[str] = ()) -> None:
    """Writes samples in the format `read_csv` reads; `comments` become leading '#' lines."""
    with open(path, "w", newline="") as f:
        for line in comments:
            f.write(f"# {line}\n")
        writer = csv.writer(f)
        columns = [VELOCITY_COLUMN, CURRENT_COLUMN] + ([VOLTAGE_COLUMN] if samples.voltage is not None else [])
        writer.writerow(columns)
        for i in range(len(samples)):
            row = [samples.velocity[i], samples.current[i]] + ([samples.voltage[i]] if samples.voltage is not None
                                                                 else [])
            writer.writerow([f"{v:.9g}" for v in row])


# --------------------------------------------------------------------------------------------------------------------
# Eq. (1): current <-> torque
# --------------------------------------------------------------------------------------------------------------------
def current_to_torque(current, unit: drivetrain_lib.ActuationUnit) -> np.ndarray:
    """Output-shaft torque T = K_T i_m n [N m] (eq. 1) of motor current i_m [A]."""
    return np.asarray(current, dtype=float) * unit.torque_constant * unit.ratio


def torque_to_current(torque, unit: drivetrain_lib.ActuationUnit) -> np.ndarray:
    """Motor current i_m = T / (K_T n) [A] that produces output torque T [N m] (inverse of eq. 1)."""
    return np.asarray(torque, dtype=float) / (unit.torque_constant * unit.ratio)


# --------------------------------------------------------------------------------------------------------------------
# Eq. (2): the fit
# --------------------------------------------------------------------------------------------------------------------
def friction_model(velocity, f1: float, f2: float) -> np.ndarray:
    """tau = f1 qdot + f2 sign(qdot) (eq. 2)."""
    velocity = np.asarray(velocity, dtype=float)
    return f1 * velocity + f2 * np.sign(velocity)


def r_squared(y, y_pred) -> float:
    """Coefficient of determination 1 - SS_res / SS_tot (SS_tot about the mean of y)."""
    y = np.asarray(y, dtype=float)
    y_pred = np.asarray(y_pred, dtype=float)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    ss_res = float(np.sum((y - y_pred) ** 2))
    if ss_tot == 0.0:
        return 1.0 if ss_res == 0.0 else float("nan")
    return 1.0 - ss_res / ss_tot


@dataclasses.dataclass(frozen=True)
class FrictionFit:
    """Result of the eq. (2) least-squares fit."""

    f1: float                # viscous coefficient [N m s/rad]
    f2: float                # Coulomb coefficient [N m]
    r2: float                # R^2 of the fitted samples
    rmse: float              # root-mean-square residual [N m]
    n_samples: int           # samples used
    n_positive: int
    n_negative: int
    n_excluded: int          # samples within the near-zero velocity band
    velocity_band: float     # [rad/s]
    f1_stderr: float         # standard errors of the coefficients (nan with only 2 dof of freedom left)
    f2_stderr: float

    def predict(self, velocity) -> np.ndarray:
        return friction_model(velocity, self.f1, self.f2)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def fit_friction(velocity, torque, velocity_band: float = DEFAULT_VELOCITY_BAND) -> FrictionFit:
    """Linear least squares for tau = f1 qdot + f2 sign(qdot) (eq. 2) over both directions of motion.

    Args:
      velocity: joint velocities [rad/s].
      torque: friction torques at the output shaft [N m] (the torque the actuator supplies at constant velocity).
      velocity_band: samples with |qdot| <= velocity_band are excluded (stiction / breakaway region).

    Raises:
      FrictionDataError: fewer than `MIN_SAMPLES_PER_DIRECTION` samples in a direction, or all samples at one speed
        (then qdot and sign(qdot) are collinear and f1, f2 cannot be separated), or non-finite input.
    """
    velocity = np.asarray(velocity, dtype=float).reshape(-1)
    torque = np.asarray(torque, dtype=float).reshape(-1)
    if velocity.shape != torque.shape:
        raise FrictionDataError(f"velocity ({velocity.size}) and torque ({torque.size}) sample counts differ")
    if not (np.all(np.isfinite(velocity)) and np.all(np.isfinite(torque))):
        raise FrictionDataError("velocity and torque samples must be finite numbers")
    if not (math.isfinite(velocity_band) and velocity_band >= 0):
        raise FrictionDataError(f"velocity_band={velocity_band!r} must be a finite speed >= 0 rad/s")
    keep = np.abs(velocity) > velocity_band
    qd, tau = velocity[keep], torque[keep]
    n_pos, n_neg = int(np.sum(qd > 0)), int(np.sum(qd < 0))
    for name, count, sign in (("positive", n_pos, ">"), ("negative", n_neg, "<")):
        if count < MIN_SAMPLES_PER_DIRECTION:
            raise FrictionDataError(
                f"only {count} sample(s) in the {name} direction (joint_velocity {sign} "
                f"{'+' if sign == '>' else '-'}{velocity_band:g} rad/s, outside the near-zero band); eq. (2) is "
                f"fitted on both directions and needs at least {MIN_SAMPLES_PER_DIRECTION} per direction "
                f"({velocity.size} samples read, {int(np.sum(~keep))} within the band)")
    speeds = np.abs(qd)
    if np.ptp(speeds) <= 1e-9 * max(1.0, float(speeds.max())):
        raise FrictionDataError(
            f"all samples are at one speed |joint_velocity| = {speeds[0]:g} rad/s: f1 (viscous) and f2 (Coulomb) "
            f"cannot be separated; measure at two or more different constant velocities")
    design = np.column_stack([qd, np.sign(qd)])
    coef, _, rank, _ = np.linalg.lstsq(design, tau, rcond=None)
    if rank < 2:  # unreachable after the checks above, kept as a guard
        raise FrictionDataError("the samples do not determine f1 and f2 (rank-deficient design matrix)")
    f1, f2 = (float(c) for c in coef)
    pred = design @ coef
    residual = tau - pred
    dof = qd.size - 2
    if dof > 0:
        sigma2 = float(residual @ residual) / dof
        cov = sigma2 * np.linalg.inv(design.T @ design)
        f1_se, f2_se = (float(s) for s in np.sqrt(np.diag(cov)))
    else:
        f1_se = f2_se = float("nan")
    return FrictionFit(f1=f1, f2=f2, r2=r_squared(tau, pred), rmse=float(np.sqrt(np.mean(residual**2))),
                       n_samples=int(qd.size), n_positive=n_pos, n_negative=n_neg, n_excluded=int(np.sum(~keep)),
                       velocity_band=float(velocity_band), f1_stderr=f1_se, f2_stderr=f2_se)


def identify(samples: Samples, joint: str, drivetrain: drivetrain_lib.DrivetrainSpec = None,
             velocity_band: float = DEFAULT_VELOCITY_BAND):
    """Eq. (1) then eq. (2): returns (fit, torque [N m]) of the samples of actuation unit `joint`."""
    unit = drivetrain_lib.load_drivetrain(drivetrain).unit(joint)
    torque = current_to_torque(samples.current, unit)
    return fit_friction(samples.velocity, torque, velocity_band=velocity_band), torque


# --------------------------------------------------------------------------------------------------------------------
# Output: drivetrain JSON and the Fig. 2 plot
# --------------------------------------------------------------------------------------------------------------------
def identified_drivetrain(fit: FrictionFit, joint: str,
                          base: drivetrain_lib.DrivetrainSpec = None) -> drivetrain_lib.Drivetrain:
    """`base` with the joint type's viscous_friction = f1 and coulomb_friction = f2."""
    for name, value in (("f1 (viscous)", fit.f1), ("f2 (Coulomb)", fit.f2)):
        if value < 0:
            raise FrictionDataError(
                f"identified {name} = {value:.4g} is negative, which no passive friction can be; check the current "
                f"sign convention (--abs_current), the torque constant and the data before using it in the model")
    return drivetrain_lib.load_drivetrain(base).replace(
        {joint: {"viscous_friction": fit.f1, "coulomb_friction": fit.f2}})


def write_params(path: str, fit: FrictionFit, joint: str, base: drivetrain_lib.DrivetrainSpec = None,
                 source: Optional[str] = None) -> drivetrain_lib.Drivetrain:
    """Writes `{"hip": {...}, "knee": {...}, "fit": {joint: {...}}}` for `load_drivetrain` / the suite.

    If `path` already exists and holds a drivetrain JSON, it is the base (so a hip run and a knee run into the same
    file accumulate) and its "fit" records of other joints are kept; otherwise `base` (None: package defaults).
    """
    fits = {}
    if os.path.isfile(path):
        with open(path) as f:
            try:
                existing = json.load(f)
            except json.JSONDecodeError as e:
                raise FrictionDataError(f"{path} exists but is not valid JSON ({e}); not overwriting it") from None
        base = path
        if isinstance(existing, dict) and isinstance(existing.get("fit"), dict):
            fits = dict(existing["fit"])
    drivetrain = identified_drivetrain(fit, joint, base)
    record = fit.to_dict()
    if source is not None:
        record["source"] = source
    fits[joint] = record
    data = drivetrain.to_dict()
    data["fit"] = fits
    with open(path, "w") as f:
        json.dump(data, f, indent=2)
    return drivetrain


def plot_fit(path: str, velocity, torque, fit: FrictionFit, joint: str, title: Optional[str] = None) -> None:
    """Data and fitted eq. (2) (the paper's Fig. 2): torque vs velocity, both directions, excluded band in grey."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    velocity = np.asarray(velocity, dtype=float)
    torque = np.asarray(torque, dtype=float)
    used = np.abs(velocity) > fit.velocity_band
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    ax.plot(velocity[used], torque[used], "o", ms=4, color="tab:blue", label=f"samples (n={fit.n_samples})")
    if np.any(~used):
        ax.plot(velocity[~used], torque[~used], "x", ms=5, color="0.6",
                label=f"excluded, |q̇| ≤ {fit.velocity_band:g} rad/s (n={fit.n_excluded})")
    vmax = float(np.max(np.abs(velocity))) * 1.05
    for lo, hi in ((-vmax, -fit.velocity_band), (fit.velocity_band, vmax)):
        if hi > lo:
            v = np.linspace(lo, hi, 50)
            ax.plot(v, fit.predict(v), "-", color="tab:red", lw=2,
                    label=(f"τ = {fit.f1:.4g} q̇ + {fit.f2:.4g} sign(q̇),  R² = {fit.r2:.4f}" if lo < 0 else None))
    ax.axhline(0, color="0.8", lw=0.8)
    ax.axvline(0, color="0.8", lw=0.8)
    ax.set_xlabel("joint velocity q̇ [rad/s]")
    ax.set_ylabel("friction torque τ [N m]")
    ax.set_title(title or f"{joint} actuation unit friction model (eq. 2)")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------------------------------------------------
# The simulated experiment
# --------------------------------------------------------------------------------------------------------------------
#: Default constant-velocity sweep [rad/s] (each run in both directions). The top speeds stay below the no-load
#: speeds at 48 V (hip about 11 rad/s, knee about 5 rad/s with the default K_T and n).
DEFAULT_SIM_VELOCITIES = (0.2, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
#: Physics step of the task suite (tasks.Trot physics_timestep).
SIM_TIMESTEP = 0.0002
#: Distance kept from the passive knee's limits (0 ... 1.57 rad) and from the actuated joints' +-1.25 rad [rad].
LIMIT_MARGIN = 0.15
#: Angles of the held joints [rad]: the arm during the hip experiment, the hip during the knee experiment.
HOLD_ARM_FOR_HIP = 0.5
HOLD_HIP_FOR_KNEE = -0.3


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


def _sweep_range(joint: str):
    """(low, high) travel of the driven joint, clear of its +-1.25 rad range and of the passive-knee limits."""
    knee_lo, knee_hi = 0.0 + LIMIT_MARGIN, 1.57 - LIMIT_MARGIN   # passive knee q_knee = q_arm - q_hip
    own_lo, own_hi = -1.25 + LIMIT_MARGIN, 1.25 - LIMIT_MARGIN
    if joint == "hip":
        lo, hi = HOLD_ARM_FOR_HIP - knee_hi, HOLD_ARM_FOR_HIP - knee_lo
    else:
        lo, hi = HOLD_HIP_FOR_KNEE + knee_lo, HOLD_HIP_FOR_KNEE + knee_hi
    return max(lo, own_lo), min(hi, own_hi)


def simulate_experiment(joint: str, drivetrain: drivetrain_lib.DrivetrainSpec = None, leg: str = "RF",
                        velocities: Sequence[float] = DEFAULT_SIM_VELOCITIES, gravity: bool = False,
                        bias_correction: bool = True, timestep: float = SIM_TIMESTEP, window: float = 0.02,
                        max_windows_per_pass: int = 6, acceleration: float = 60.0, natural_frequency: float = 120.0,
                        settle_time: float = 0.1, max_travel: Optional[float] = None) -> SimulatedExperiment:
    """The constant-velocity friction experiment on the MuJoCo model of Laelaps II.

    The robot hangs in the air: the Laelaps entity is attached to a plain composer Arena without a free joint, so the
    trunk is welded to the world and nothing touches the ground. Every actuated joint is held by a stiff PD loop at
    the physics rate, except the driven one (`joint` of `leg`), which tracks a trapezoidal-velocity trajectory back
    and forth across its free travel at each speed of `velocities`, once in each direction. In the constant-velocity
    part of each pass (after `settle_time`), the torque is averaged over windows of `window` seconds; each window is
    one CSV sample, like one multimeter reading of the paper.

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
      timestep: physics step [s] (the suite's 0.2 ms by default).
      window: averaging window per sample [s].
      max_windows_per_pass: at most this many samples per pass (evenly spread over its constant-velocity part).
      acceleration: ramp acceleration of the trapezoidal passes [rad/s^2].
      natural_frequency: bandwidth of the PD loops [rad/s]; gains kp = J w^2, kv = 2 J w with J the joint armature.
      settle_time: time skipped after the ramp before sampling [s].
      max_travel: shorten the sweep to this travel [rad] about the middle of the free range (slow-speed probes).
    """
    import mujoco
    from dm_control import composer, mjcf
    from laelaps_dmc.robot import LEGS, Laelaps

    if joint not in drivetrain_lib.JOINT_TYPES:
        raise ValueError(f"unknown joint {joint!r}; expected one of {drivetrain_lib.JOINT_TYPES}")
    if leg not in LEGS:
        raise ValueError(f"unknown leg {leg!r}; expected one of {LEGS}")
    velocities = [float(v) for v in velocities]
    if not velocities or any(not (math.isfinite(v) and v > 0) for v in velocities):
        raise ValueError(f"velocities={velocities!r} must be positive speeds [rad/s]")
    dt = drivetrain_lib.load_drivetrain(drivetrain)
    unit = dt.unit(joint)

    robot = Laelaps(drivetrain=dt)
    arena = composer.Arena()
    arena.attach(robot)  # no free joint: the trunk is welded to the world ("hung in the air")
    option = arena.mjcf_model.option
    option.timestep = timestep
    option.integrator = "implicitfast"  # as in tasks.Trot
    option.noslip_iterations = 0
    option.cone = "pyramidal"
    if not gravity:
        option.gravity = (0.0, 0.0, 0.0)
    physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
    m, d = physics.model.ptr, physics.data.ptr

    leg_index = LEGS.index(leg)
    driven = (robot.hip_joints if joint == "hip" else robot.knee_motor_joints)[leg_index]
    actuated = list(robot.actuated_joints)
    k_driven = actuated.index(driven)
    jnt = physics.bind(actuated)
    dof = np.asarray(jnt.dofadr, dtype=int)
    qadr = np.asarray(jnt.qposadr, dtype=int)
    d_dof = int(dof[k_driven])
    inertia = np.asarray(jnt.armature, dtype=float) + 0.01  # armature dominates; + a little for the links
    kp = inertia * natural_frequency**2
    kv = 2.0 * inertia * natural_frequency
    limit = np.asarray(physics.bind(robot.actuators).ctrlrange, dtype=float)[:, 1]

    lo, hi = _sweep_range(joint)
    if max_travel is not None and max_travel < hi - lo:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5 * max_travel, mid + 0.5 * max_travel
    q_hip = np.full(4, 0.0)
    q_arm = np.full(4, HOLD_ARM_FOR_HIP)
    if joint == "hip":
        q_hip[leg_index] = lo
    else:
        q_hip[leg_index] = HOLD_HIP_FOR_KNEE
        q_arm[leg_index] = lo
    robot.set_leg_pose(physics, q_hip, q_arm)
    physics.forward()
    q_hold = physics.data.qpos[qadr].copy()
    ctrl = np.zeros(len(actuated))

    fric_type = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)

    def step(q_des_driven: float, v_des_driven: float, record: bool, a_des_driven: float = 0.0):
        q = d.qpos[qadr]
        v = d.qvel[dof]
        q_des = q_hold.copy()
        v_des = np.zeros_like(q_des)
        q_des[k_driven], v_des[k_driven] = q_des_driven, v_des_driven
        tau = kp * (q_des - q) + kv * (v_des - v)
        tau[k_driven] += inertia[k_driven] * a_des_driven  # acceleration feedforward: shorter ramp transients
        np.clip(tau, -limit, limit, out=ctrl)
        d.ctrl[:] = ctrl
        qdot = float(d.qvel[d_dof])
        mujoco.mj_step(m, d)  # forces below belong to the state the step started from (qdot above)
        if not record:
            return None
        rows = np.flatnonzero((d.efc_type[:d.nefc] == fric_type) & (d.efc_id[:d.nefc] == d_dof))
        f_fric = float(d.efc_force[rows].sum()) if rows.size else 0.0
        act = float(d.qfrc_actuator[d_dof])
        known = float(d.qfrc_bias[d_dof] - d.qfrc_spring[d_dof] - (d.qfrc_constraint[d_dof] - f_fric))
        return qdot, act, act - known, -f_fric

    def hold(duration: float, q_target: float):
        for _ in range(int(round(duration / timestep))):
            step(q_target, 0.0, False)

    n_window = max(1, int(round(window / timestep)))
    out = {k: [] for k in ("velocity", "torque", "raw", "fric", "vstd", "vdrift")}
    q_now = lo
    hold(0.2, q_now)
    for speed in velocities:
        for target in (hi, lo):
            sign = 1.0 if target > q_now else -1.0
            dist = abs(target - q_now)
            t_ramp = speed / acceleration
            if acceleration * t_ramp**2 > dist:  # too fast for a cruise phase within the travel
                raise ValueError(f"speed {speed} rad/s cannot reach a constant-velocity phase over the "
                                 f"{dist:.2f} rad travel with acceleration {acceleration} rad/s^2")
            t_cruise = (dist - acceleration * t_ramp**2) / speed
            total = 2 * t_ramp + t_cruise
            n_steps = int(math.ceil(total / timestep))
            first = int(math.ceil((t_ramp + settle_time) / timestep))
            last = int(math.floor((t_ramp + t_cruise) / timestep))
            n_avail = (last - first) // n_window
            if n_avail < 1:
                raise ValueError(f"speed {speed} rad/s leaves no {window} s window of constant velocity after "
                                 f"{settle_time} s settling over the {dist:.2f} rad travel; lower the speed")
            picks = np.unique(np.linspace(0, n_avail - 1, min(n_avail, max_windows_per_pass)).round().astype(int))
            starts = set(int(first + p * n_window) for p in picks)
            acc = None
            for i in range(n_steps):
                t = (i + 1) * timestep
                if t < t_ramp:
                    s, vel, a = 0.5 * acceleration * t**2, acceleration * t, acceleration
                elif t < t_ramp + t_cruise:
                    s, vel, a = 0.5 * acceleration * t_ramp**2 + speed * (t - t_ramp), speed, 0.0
                else:
                    tr = max(min(total - t, t_ramp), 0.0)
                    s, vel, a = dist - 0.5 * acceleration * tr**2, acceleration * tr, (-acceleration if tr else 0.0)
                if i in starts:
                    acc = []
                rec = step(q_now + sign * s, sign * vel, acc is not None, sign * a)
                if acc is not None:
                    acc.append(rec)
                    if len(acc) == n_window:
                        a = np.asarray(acc)
                        out["velocity"].append(a[:, 0].mean())
                        out["raw"].append(a[:, 1].mean())
                        out["torque"].append(a[:, 2].mean())
                        out["fric"].append(a[:, 3].mean())
                        out["vstd"].append(a[:, 0].std())
                        out["vdrift"].append(a[-1, 0] - a[0, 0])
                        acc = None
            q_now = target
            hold(0.05, q_now)

    velocity = np.asarray(out["velocity"])
    torque = np.asarray(out["torque"] if bias_correction else out["raw"])
    current = torque_to_current(torque, unit)
    voltage = unit.winding_resistance * current + unit.torque_constant * unit.ratio * velocity  # steady-state DC motor
    info = dict(joint=joint, leg=leg, joint_name=driven.full_identifier, velocities=velocities, gravity=gravity,
                bias_correction=bias_correction, timestep=timestep, window=window, travel=(lo, hi),
                held=(("arm", HOLD_ARM_FOR_HIP) if joint == "hip" else ("hip", HOLD_HIP_FOR_KNEE)),
                sim_time=float(physics.data.time))
    return SimulatedExperiment(samples=Samples(velocity, current, voltage), torque=torque,
                               raw_torque=np.asarray(out["raw"]), friction_force=np.asarray(out["fric"]),
                               velocity_std=np.asarray(out["vstd"]), model_f1=unit.viscous_friction,
                               model_f2=unit.coulomb_friction, info=info)


# --------------------------------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m laelaps_dmc.identify_friction",
        description="Identify the drivetrain friction tau = f1 qdot + f2 sign(qdot) (paper eq. 2) of one "
                    "actuation unit from constant-velocity current measurements (eq. 1: T = K_T i_m n), or run "
                    "the same experiment on the MuJoCo model (--simulate).",
        epilog=CSV_HELP + "\n\nExamples:\n"
               "  python -m laelaps_dmc.identify_friction hip.csv --joint hip --plot hip.png --output params.json\n"
               "  python -m laelaps_dmc.identify_friction knee.csv --joint knee --output params.json  # adds knee\n"
               "  python -m laelaps_dmc.identify_friction --simulate --joint hip --output_csv hip_sim.csv\n"
               "Then: suite.load('laelaps', 'trot_energy', task_kwargs={'drivetrain': 'params.json'})",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("data", nargs="?", help="CSV of samples (omit with --simulate)")
    parser.add_argument("--joint", required=True, choices=drivetrain_lib.JOINT_TYPES,
                        help="actuation unit: hip, or knee (the unit driving the knee transmission arm)")
    parser.add_argument("--plot", metavar="PNG", help="draw the samples and the fitted line (paper Fig. 2)")
    parser.add_argument("--output", metavar="JSON",
                        help="write the drivetrain with the identified f1 (damping), f2 (frictionloss) of --joint; "
                             "an existing file is the base, so hip and knee runs into one file accumulate")
    parser.add_argument("--velocity_band", type=float, default=DEFAULT_VELOCITY_BAND, metavar="B",
                        help="exclude samples with |joint_velocity| <= B rad/s (default %(default)s)")
    parser.add_argument("--drivetrain", metavar="JSON",
                        help="drivetrain table for K_T and n (and the simulated model); default: package defaults")
    parser.add_argument("--abs_current", action="store_true",
                        help="the current column holds magnitudes; take the torque sign from the velocity")
    sim = parser.add_argument_group("simulated experiment")
    sim.add_argument("--simulate", action="store_true",
                     help="drive the joint of the MuJoCo model (hung in the air, other joints held) at constant "
                          "velocities and fit the recorded torque")
    sim.add_argument("--output_csv", metavar="CSV", help="write the simulated samples in the CSV format above")
    sim.add_argument("--leg", default="RF", help="leg whose joint is driven (default %(default)s)")
    sim.add_argument("--velocities", default=",".join(f"{v:g}" for v in DEFAULT_SIM_VELOCITIES),
                     help="comma-separated constant speeds in rad/s, each run both ways (default %(default)s)")
    sim.add_argument("--gravity", action="store_true", help="keep gravity on (default off)")
    sim.add_argument("--no_bias_correction", action="store_true",
                     help="record the raw actuator torque instead of subtracting the model's known "
                          "non-friction loads (Coriolis, gravity, knee-loop constraint)")
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    try:
        base = drivetrain_lib.load_drivetrain(args.drivetrain)
        unit = base.unit(args.joint)
        source = args.data
        if args.simulate:
            if args.data:
                raise FrictionDataError("give either a DATA.csv or --simulate, not both")
            try:
                velocities = [float(v) for v in args.velocities.split(",") if v.strip()]
            except ValueError:
                raise FrictionDataError(f"--velocities {args.velocities!r} must be comma-separated numbers") from None
            exp = simulate_experiment(args.joint, base, leg=args.leg, velocities=velocities, gravity=args.gravity,
                                      bias_correction=not args.no_bias_correction)
            samples = exp.samples
            source = f"simulated: {exp.info['joint_name']}, {len(samples)} samples"
            print(f"simulated {exp.info['sim_time']:.1f} s on {exp.info['joint_name']} (travel "
                  f"{exp.info['travel'][0]:+.2f} .. {exp.info['travel'][1]:+.2f} rad, gravity "
                  f"{'on' if args.gravity else 'off'}, bias correction {'off' if args.no_bias_correction else 'on'})")
            if args.output_csv:
                write_csv(args.output_csv, samples, comments=[
                    f"laelaps_dmc.identify_friction --simulate --joint {args.joint} --leg {args.leg}",
                    f"model f1={exp.model_f1:g} N m s/rad, f2={exp.model_f2:g} N m; K_T={unit.torque_constant:g} "
                    f"N m/A, n={unit.ratio:.6g}; voltage = R i + K_T n qdot with R={unit.winding_resistance:g} ohm",
                    "joint_velocity [rad/s], motor_current [A], voltage [V]"])
                print(f"wrote {args.output_csv}")
        elif not args.data:
            raise FrictionDataError("no DATA.csv given (or use --simulate)")
        else:
            samples = read_csv(args.data, abs_current=args.abs_current)
        fit, torque = identify(samples, args.joint, base, velocity_band=args.velocity_band)
        print(f"{args.joint}: f1 = {fit.f1:.5g} N m s/rad (+-{fit.f1_stderr:.2g}), "
              f"f2 = {fit.f2:.5g} N m (+-{fit.f2_stderr:.2g}), R^2 = {fit.r2:.6f}, RMSE = {fit.rmse:.3g} N m, "
              f"{fit.n_samples} samples ({fit.n_positive} +, {fit.n_negative} -; {fit.n_excluded} excluded within "
              f"|qdot| <= {fit.velocity_band:g} rad/s); K_T = {unit.torque_constant:g} N m/A, "
              f"n = gearbox x belt = {unit.ratio:.5g}")
        if args.simulate:
            e1 = (fit.f1 - exp.model_f1) / exp.model_f1 if exp.model_f1 else float("nan")
            e2 = (fit.f2 - exp.model_f2) / exp.model_f2 if exp.model_f2 else float("nan")
            print(f"model: f1 = {exp.model_f1:.5g}, f2 = {exp.model_f2:.5g}; fit error f1 {e1:+.3%}, f2 {e2:+.3%}")
        if args.plot:
            plot_fit(args.plot, samples.velocity, torque, fit, args.joint,
                     title=f"{args.joint} friction model (eq. 2){' - simulated' if args.simulate else ''}")
            print(f"wrote {args.plot}")
        if args.output:
            write_params(args.output, fit, args.joint, base=base, source=source)
            print(f"wrote {args.output} (load with drivetrain={args.output!r})")
    except FrictionDataError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
