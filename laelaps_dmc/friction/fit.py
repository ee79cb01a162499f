"""The friction model of an actuation unit (paper section 2.2, eq. 2) and its least-squares fit.

At constant velocity the torque an actuation unit supplies at its output shaft is its friction,

    tau_i = f1 qdot_i + f2 sign(qdot_i)             (2)

with f1 the viscous coefficient [N m s/rad] (MJCF `damping`) and f2 the Coulomb coefficient [N m] (MJCF
`frictionloss`). `fit_friction` finds f1, f2 by linear least squares on both directions of motion at once (the
paper's Fig. 2), leaving out the near-zero band where the joint sticks; `identify` first turns the measured motor
current into that torque with eq. (1) (`measurements.current_to_torque`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc.friction.measurements import FrictionDataError, Samples, current_to_torque

#: Samples with |qdot| <= this [rad/s] are excluded from the fit by default: near zero velocity the joint sticks
#: and eq. (2) (a pure sign function) does not describe the breakaway region.
DEFAULT_VELOCITY_BAND = 0.05
#: Eq. (2) has two unknowns; each direction of motion needs at least this many samples.
MIN_SAMPLES_PER_DIRECTION = 3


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
