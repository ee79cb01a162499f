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

    python -m laelaps_dmc.identify_friction hip.csv --joint hip --plot hip.png --output params.json
    python -m laelaps_dmc.identify_friction knee.csv --joint knee --output params.json   # adds the knee
    python -m laelaps_dmc.identify_friction --simulate --joint knee --output_csv knee_sim.csv --plot knee.png
    then: suite.load("laelaps", "trot_energy", task_kwargs={"drivetrain": "params.json"})
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import re
from typing import Iterable, Optional, Sequence

import mujoco
import numpy as np
from absl import flags
from dm_control import composer, mjcf

from laelaps_dmc import cli
from laelaps_dmc.control import controller
from laelaps_dmc.env import scene
from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc.env.robot import LEGS, Laelaps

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


# `--help` prints the module docstring: the CSV format belongs there.
__doc__ += "\n" + CSV_HELP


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
#: Physics step [s]: the scene's, so the stand simulates like the task suite.
SIM_TIMESTEP = scene.timestep()
#: Distance kept from the passive knee's limits (0 ... 1.57 rad) and from the actuated joints' +-1.25 rad [rad].
LIMIT_MARGIN = 0.15
#: Angles of the held joints [rad]: the arm during the hip experiment, the hip during the knee experiment.
HOLD_ARM_FOR_HIP = 0.5
HOLD_HIP_FOR_KNEE = -0.3
#: Added to each joint's armature for the PV gains [kg m^2]: the armature dominates, the links add a little.
LINK_INERTIA = 0.01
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


def _sweep_range(joint: str):
    """(low, high) travel of the driven joint [rad], clear of its +-1.25 rad range and of the passive-knee limits."""
    knee_lo, knee_hi = 0.0 + LIMIT_MARGIN, 1.57 - LIMIT_MARGIN   # passive knee q_knee = q_arm - q_hip
    own_lo, own_hi = -1.25 + LIMIT_MARGIN, 1.25 - LIMIT_MARGIN
    if joint == "hip":
        lo, hi = HOLD_ARM_FOR_HIP - knee_hi, HOLD_ARM_FOR_HIP - knee_lo
    else:
        lo, hi = HOLD_HIP_FOR_KNEE + knee_lo, HOLD_HIP_FOR_KNEE + knee_hi
    return max(lo, own_lo), min(hi, own_hi)


def _travel(joint: str, max_travel: Optional[float]):
    """`_sweep_range`, shortened to `max_travel` [rad] about its middle when given (slow-speed probes)."""
    lo, hi = _sweep_range(joint)
    if max_travel is not None and max_travel < hi - lo:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5 * max_travel, mid + 0.5 * max_travel
    return lo, hi


def hung_robot(drivetrain: drivetrain_lib.Drivetrain, timestep: float = SIM_TIMESTEP, gravity: bool = False):
    """(robot, physics) of Laelaps hung in the air: attached to a bare composer Arena without a free joint, so the
    trunk is welded to the world and nothing touches the ground; the scene's solver options, gravity optional."""
    arena = composer.Arena()
    robot = Laelaps(drivetrain=drivetrain)
    arena.attach(robot)
    scene.apply_options(arena.mjcf_model, timestep=timestep, gravity=None if gravity else "0 0 0")
    return robot, mjcf.Physics.from_mjcf_model(arena.mjcf_model)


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


class TestStand:
    """The hung robot under PV joint control at the physics rate: one joint is driven, the others hold their pose.

    The driven joint is `joint` ("hip", or "knee": the unit driving the transmission arm `<leg>_knee_motor`) of
    `leg`; it starts at the low end `lo` of its travel [rad]. Gains kp = J w^2 [N m/rad], kv = 2 J w [N m s/rad]
    (critically damped at w = `natural_frequency` [rad/s], J = armature + `LINK_INERTIA`).
    """

    __test__ = False  # not a pytest class

    def __init__(self, joint: str, leg: str, drivetrain: drivetrain_lib.Drivetrain, timestep: float = SIM_TIMESTEP,
                 gravity: bool = False, natural_frequency: float = 120.0, max_travel: Optional[float] = None):
        self.timestep = timestep
        self.robot, self.physics = hung_robot(drivetrain, timestep, gravity)
        self._m, self._d = self.physics.model.ptr, self.physics.data.ptr
        leg_index = LEGS.index(leg)
        self.driven = (self.robot.hip_joints if joint == "hip" else self.robot.knee_motor_joints)[leg_index]
        actuated = list(self.robot.actuated_joints)
        self._k = actuated.index(self.driven)
        jnt = self.physics.bind(actuated)
        self._dof = np.asarray(jnt.dofadr, dtype=int)
        self._qadr = np.asarray(jnt.qposadr, dtype=int)
        self._d_dof = int(self._dof[self._k])
        self._inertia = np.asarray(jnt.armature, dtype=float) + LINK_INERTIA
        self._kp = self._inertia * natural_frequency**2
        self._kv = 2.0 * self._inertia * natural_frequency
        self._limit = np.asarray(self.physics.bind(self.robot.actuators).ctrlrange, dtype=float)[:, 1]
        self._fric_type = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
        self._tau = np.empty(len(actuated))

        self.lo, self.hi = _travel(joint, max_travel)
        q_hip, q_arm = np.full(4, 0.0), np.full(4, HOLD_ARM_FOR_HIP)
        if joint == "hip":
            q_hip[leg_index] = self.lo
        else:
            q_hip[leg_index], q_arm[leg_index] = HOLD_HIP_FOR_KNEE, self.lo
        self.robot.set_leg_pose(self.physics, q_hip, q_arm)
        self.physics.forward()
        self._q_hold = self.physics.data.qpos[self._qadr].copy()

    def step(self, q_des: float, v_des: float, a_des: float = 0.0, record: bool = False):
        """One physics step with the driven joint's target angle [rad], velocity [rad/s], acceleration [rad/s^2].

        Returns None, or with `record` (qdot [rad/s], actuator torque [N m], actuator torque less the model's known
        non-friction loads [N m], the frictionloss force opposing the motion [N m]) of the driven dof.
        """
        m, d, k, dof = self._m, self._d, self._k, self._d_dof
        q_target = self._q_hold.copy()
        v_target = np.zeros_like(q_target)
        q_target[k], v_target[k] = q_des, v_des
        tau = controller.pv_torque(q_target, v_target, d.qpos[self._qadr], d.qvel[self._dof], self._kp, self._kv,
                                   self._limit, out=self._tau)
        # Acceleration feed-forward J a (shorter ramp transients): the stand's addition to the PV law.
        tau[k] = min(max(tau[k] + self._inertia[k] * a_des, -self._limit[k]), self._limit[k])
        d.ctrl[:] = tau
        qdot = float(d.qvel[dof])
        mujoco.mj_step(m, d)  # the forces below belong to the state the step started from (qdot above)
        if not record:
            return None
        rows = np.flatnonzero((d.efc_type[:d.nefc] == self._fric_type) & (d.efc_id[:d.nefc] == dof))
        f_fric = float(d.efc_force[rows].sum()) if rows.size else 0.0
        act = float(d.qfrc_actuator[dof])
        known = float(d.qfrc_bias[dof] - d.qfrc_spring[dof] - (d.qfrc_constraint[dof] - f_fric))
        return qdot, act, act - known, -f_fric

    def hold(self, duration: float, q_target: float) -> None:
        """Holds the driven joint at `q_target` [rad] for `duration` [s]."""
        for _ in range(int(round(duration / self.timestep))):
            self.step(q_target, 0.0)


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


# --------------------------------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------------------------------
def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    flags.DEFINE_enum("joint", None, drivetrain_lib.JOINT_TYPES, "(required) actuation unit: hip, or knee (the unit "
                      "driving the knee transmission arm)", flag_values=fv)
    flags.DEFINE_string("plot", None, "PNG: draw the samples and the fitted line (paper Fig. 2)", flag_values=fv)
    flags.DEFINE_string("output", None, "JSON: write the drivetrain with the identified f1 (damping), f2 "
                        "(frictionloss) of --joint; an existing file is the base, so hip and knee runs into one "
                        "file accumulate", flag_values=fv)
    flags.DEFINE_float("velocity_band", DEFAULT_VELOCITY_BAND, "exclude samples with |joint_velocity| <= this "
                       "[rad/s] from the fit", flag_values=fv)
    flags.DEFINE_string("drivetrain", None, "drivetrain JSON for K_T and n (and the simulated model); default: "
                        "the package defaults", flag_values=fv)
    flags.DEFINE_bool("abs_current", False, "the current column holds magnitudes; take the torque sign from the "
                      "velocity", flag_values=fv)
    flags.DEFINE_bool("simulate", False, "drive the joint of the MuJoCo model (hung in the air, other joints held) "
                      "at constant velocities and fit the recorded torque, instead of reading a CSV", flag_values=fv)
    flags.DEFINE_string("output_csv", None, "with --simulate: write the simulated samples in the CSV format",
                        flag_values=fv)
    flags.DEFINE_enum("leg", "RF", LEGS, "with --simulate: the leg whose joint is driven", flag_values=fv)
    flags.DEFINE_list("velocities", [f"{v:g}" for v in DEFAULT_SIM_VELOCITIES], "with --simulate: constant "
                      "speeds [rad/s], comma-separated, each run both ways", flag_values=fv)
    flags.DEFINE_bool("gravity", False, "with --simulate: keep gravity on", flag_values=fv)
    flags.DEFINE_bool("bias_correction", True, "with --simulate: subtract the model's known non-friction loads "
                      "(Coriolis, gravity, knee-loop constraint) from the actuator torque; --nobias_correction "
                      "records the raw actuator torque", flag_values=fv)


def _velocities(values: Sequence[str]) -> list:
    """--velocities as positive finite speeds [rad/s]."""
    try:
        out = [float(v) for v in values]
    except ValueError:
        out = []
    if not out or not all(math.isfinite(v) and v > 0 for v in out):
        raise cli.FlagError(f"--velocities={','.join(values)!r}: expected positive speeds [rad/s] separated by "
                            f"commas, e.g. 0.5,1.5,3")
    return out


def _drivetrain(path: Optional[str]) -> drivetrain_lib.Drivetrain:
    """--drivetrain loaded, its errors as one FlagError naming the file and the expected content."""
    try:
        return drivetrain_lib.load_drivetrain(path)
    except (ValueError, TypeError) as e:
        raise cli.FlagError(f"--drivetrain={path!r}: {e}; expected a JSON object {{\"hip\": {{field: value}}, "
                            f"\"knee\": {{...}}}} of drivetrain fields, as --output writes") from None


def _simulate(f, base: drivetrain_lib.Drivetrain, unit: drivetrain_lib.ActuationUnit):
    """--simulate: the experiment on the model, reported and (with --output_csv) written; returns it."""
    exp = simulate_experiment(f.joint, base, leg=f.leg, velocities=_velocities(f.velocities), gravity=f.gravity,
                              bias_correction=f.bias_correction)
    print(f"simulated {exp.info['sim_time']:.1f} s on {exp.info['joint_name']} (travel "
          f"{exp.info['travel'][0]:+.2f} .. {exp.info['travel'][1]:+.2f} rad, gravity "
          f"{'on' if f.gravity else 'off'}, bias correction {'on' if f.bias_correction else 'off'})")
    if f.output_csv:
        write_csv(f.output_csv, exp.samples, comments=[
            f"laelaps_dmc.identify_friction --simulate --joint {f.joint} --leg {f.leg}",
            f"model f1={exp.model_f1:g} N m s/rad, f2={exp.model_f2:g} N m; K_T={unit.torque_constant:g} "
            f"N m/A, n={unit.ratio:.6g}; voltage = R i + K_T n qdot with R={unit.winding_resistance:g} ohm",
            "joint_velocity [rad/s], motor_current [A], voltage [V]"])
        print(f"wrote {f.output_csv}")
    return exp


def run(f, data: Optional[str] = None) -> int:
    """The tool on parsed flag values `f` and the CSV path `data` (None with --simulate)."""
    if f.joint is None:
        raise cli.FlagError(f"--joint is required: one of {list(drivetrain_lib.JOINT_TYPES)}")
    cli.check(math.isfinite(f.velocity_band) and f.velocity_band >= 0, "velocity_band", f.velocity_band,
              "a finite speed >= 0 rad/s")
    if f.simulate and data:
        raise cli.FlagError(f"give either a DATA.csv ({data!r}) or --simulate, not both")
    if not f.simulate and not data:
        raise cli.FlagError("no DATA.csv given (or use --simulate); see --help for the CSV format")
    cli.check(f.simulate or not f.output_csv, "output_csv", f.output_csv, "only with --simulate")
    for name in ("plot", "output", "output_csv"):  # before the fit, so a bad path does not waste a simulation
        if f[name].value:
            cli.output_file(name, f[name].value)
    base = _drivetrain(f.drivetrain)
    unit = base.unit(f.joint)
    if f.simulate:
        exp = _simulate(f, base, unit)
        samples, source = exp.samples, f"simulated: {exp.info['joint_name']}, {len(exp.samples)} samples"
    else:
        samples, source = read_csv(data, abs_current=f.abs_current), data
    fit, torque = identify(samples, f.joint, base, velocity_band=f.velocity_band)
    print(f"{f.joint}: f1 = {fit.f1:.5g} N m s/rad (+-{fit.f1_stderr:.2g}), "
          f"f2 = {fit.f2:.5g} N m (+-{fit.f2_stderr:.2g}), R^2 = {fit.r2:.6f}, RMSE = {fit.rmse:.3g} N m, "
          f"{fit.n_samples} samples ({fit.n_positive} +, {fit.n_negative} -; {fit.n_excluded} excluded within "
          f"|qdot| <= {fit.velocity_band:g} rad/s); K_T = {unit.torque_constant:g} N m/A, "
          f"n = gearbox x belt = {unit.ratio:.5g}")
    if f.simulate:
        e1 = (fit.f1 - exp.model_f1) / exp.model_f1 if exp.model_f1 else float("nan")
        e2 = (fit.f2 - exp.model_f2) / exp.model_f2 if exp.model_f2 else float("nan")
        print(f"model: f1 = {exp.model_f1:.5g}, f2 = {exp.model_f2:.5g}; fit error f1 {e1:+.3%}, f2 {e2:+.3%}")
    if f.plot:
        plot_fit(f.plot, samples.velocity, torque, fit, f.joint,
                 title=f"{f.joint} friction model (eq. 2){' - simulated' if f.simulate else ''}")
        print(f"wrote {f.plot}")
    if f.output:
        write_params(f.output, fit, f.joint, base=base, source=source)
        print(f"wrote {f.output} (load with drivetrain={f.output!r})")
    return 0


if __name__ == "__main__":
    cli.run_tool(define_flags, run, positional=1)
