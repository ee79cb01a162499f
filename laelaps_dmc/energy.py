"""Actuation energy and Cost of Transport (paper section 3.1, eqs. 6-7).

Power samples are taken at the 500 Hz control ticks of one agent step and integrated with Simpson's 1/3 rule.
Joint-side torques tau [N m] and velocities qdot [rad/s] are converted to the motor side with the total reduction n
of each actuation unit: tau_m = tau / n, qdot_m = n qdot (so tau_m qdot_m = tau qdot; gearbox losses are not
modelled beyond the identified joint friction).
"""

from __future__ import annotations

import numpy as np

GRAVITY = 9.81  #: [m/s^2], as in the MuJoCo model's default gravity


def simpson(y, dt: float, axis: int = 0) -> np.ndarray:
    """Composite Simpson 1/3 integral of uniformly spaced samples `y` with spacing `dt` [s].

    Needs an odd number of samples (an even number of intervals), which a 0.5 s agent step at 500 Hz gives
    (251 samples). Exact for polynomials up to degree 3.
    """
    y = np.moveaxis(np.asarray(y, float), axis, 0)
    n = y.shape[0]
    if n < 3 or n % 2 == 0:
        raise ValueError(f"Simpson's 1/3 rule needs an odd number >= 3 of samples, got {n}")
    return dt / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum(axis=0) + 2.0 * y[2:-1:2].sum(axis=0))


def motor_side(tau, qdot, ratio):
    """(tau_m, qdot_m): motor torque [N m] and speed [rad/s] from joint torque and speed, n = `ratio`."""
    ratio = np.asarray(ratio, float)
    return np.asarray(tau, float) / ratio, np.asarray(qdot, float) * ratio


def mechanical_power(tau, qdot, ratio):
    """sum_i |tau_m,i qdot_m,i| [W] per sample (the integrand of E_act in eq. 6); sums the last axis."""
    tau_m, qdot_m = motor_side(tau, qdot, ratio)
    return np.abs(tau_m * qdot_m).sum(axis=-1)


def electrical_loss_power(tau, ratio, torque_constant, resistance):
    """sum_i (tau_m,i / K_T,i)^2 R_i [W] per sample: Joule heating in the windings (the integrand of E_el, eq. 6)."""
    tau_m = np.asarray(tau, float) / np.asarray(ratio, float)
    return ((tau_m / np.asarray(torque_constant, float)) ** 2 * np.asarray(resistance, float)).sum(axis=-1)


def step_energies(tau, qdot, dt: float, ratio, torque_constant, resistance):
    """Eq. (6) over one agent step: (E_act, E_el) [J] from (n_samples, n_actuators) torque and velocity samples."""
    e_act = float(simpson(mechanical_power(tau, qdot, ratio), dt))
    e_el = float(simpson(electrical_loss_power(tau, ratio, torque_constant, resistance), dt))
    return e_act, e_el


def cost_of_transport(energy: float, mass: float, distance: float, gravity: float = GRAVITY) -> float:
    """CoT = E / (m g dx) (dimensionless); NaN when the robot has not moved forward (dx <= 0)."""
    if distance <= 0:
        return float("nan")
    return float(energy / (mass * gravity * distance))
