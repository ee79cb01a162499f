"""Actuation energy and Cost of Transport (paper section 3.1, eq. 6; the CoT of section 4).

`EnergyMeter` keeps the 500 Hz samples of one agent step and the episode's totals. Power samples are taken at the 500 Hz control ticks of one agent step and integrated with Simpson's 1/3 rule.
Joint-side torques tau [N m] and velocities qdot [rad/s] are converted to the motor side with the total reduction n
of each actuation unit: tau_m = tau / n, qdot_m = n qdot (so tau_m qdot_m = tau qdot; gearbox losses are not
modelled beyond the identified joint friction).
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: The task metric `cost_of_transport` when the episode's net distance is <= 0 (CoT undefined; no real CoT is
#: negative, so the metric is never NaN; `laelaps_dmc.env.metrics`).
COT_UNDEFINED = -1.0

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
    """CoT = E / (m g dx) (dimensionless, paper section 4).

    Undefined when the robot has not moved forward (dx <= 0): then `COT_UNDEFINED` (-1.0; no real CoT is
    negative), never NaN, so that it can sit in a metric; reports write it as null (`metrics.cost_of_transport_or_none`).
    """
    if not distance > 0:
        return COT_UNDEFINED
    return float(energy / (mass * gravity * distance))


@dataclasses.dataclass(frozen=True)
class StepEnergy:
    """What one agent step cost: E_act and E_el [J] (eq. 6) and the joint-acceleration integral [rad^2/s^3]."""

    mechanical: float
    electrical: float
    joint_accel_integral: float

    @property
    def total(self) -> float:
        """E_tot = E_act + E_el [J]."""
        return self.mechanical + self.electrical


class EnergyMeter:
    """The 500 Hz torque / velocity samples of an agent step, Simpson's rule over them, and the episode totals.

    Per agent step of n ticks: `record(k, tau, qdot)` at each tick k = 0 .. n-1 (the torque held over the tick and
    the velocity at its start), then `finish_step(qdot_end)` adds the end sample (the last tick's torque, zero-order
    hold, at the final velocity) and integrates the n + 1 samples.

    Args:
      ticks_per_step: n, even (Simpson's 1/3 rule needs an odd number of samples).
      dt: tick period [s].
      ratio, torque_constant, resistance: per actuator n, K_T [N m/A], R [ohm] (the drivetrain table).
    """

    def __init__(self, ticks_per_step: int, dt: float, ratio, torque_constant, resistance):
        if ticks_per_step < 2 or ticks_per_step % 2:
            raise ValueError(f"ticks_per_step={ticks_per_step} must be even and >= 2 for Simpson's 1/3 rule")
        self.ticks_per_step, self.dt = int(ticks_per_step), float(dt)
        self._ratio = np.asarray(ratio, float)
        self._k_t = np.asarray(torque_constant, float)
        self._resistance = np.asarray(resistance, float)
        n_joints = self._ratio.shape[0]
        self.tau = np.zeros((self.ticks_per_step + 1, n_joints))
        self.qdot = np.zeros((self.ticks_per_step + 1, n_joints))
        self.reset()

    def reset(self):
        """Zeroes the samples and the episode totals (episode start)."""
        self.tau[:] = 0.0
        self.qdot[:] = 0.0
        self.episode_mechanical = 0.0
        self.episode_electrical = 0.0
        self.episode_total = 0.0

    def record(self, tick: int, tau, qdot):
        self.tau[tick] = tau
        self.qdot[tick] = qdot

    def finish_step(self, qdot_end) -> StepEnergy:
        """Closes the step: eq. (6) over its samples, added to the episode totals."""
        n = self.ticks_per_step
        self.tau[n] = self.tau[n - 1]
        self.qdot[n] = qdot_end
        e_act, e_el = step_energies(self.tau, self.qdot, self.dt, self._ratio, self._k_t, self._resistance)
        qdd = np.diff(self.qdot, axis=0) / self.dt
        step = StepEnergy(mechanical=e_act, electrical=e_el,
                          joint_accel_integral=float(np.sum(qdd**2) * self.dt))
        self.episode_mechanical += e_act
        self.episode_electrical += e_el
        self.episode_total += step.total
        return step

    def cost_of_transport(self, mass: float, distance: float) -> float:
        """The episode's CoT so far: E_tot / (m g dx), `COT_UNDEFINED` for dx <= 0."""
        return cost_of_transport(self.episode_total, mass, distance)
