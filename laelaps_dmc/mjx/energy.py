"""Energy in JAX: the twin of `laelaps_dmc.control.energy` (`simpson`, eq. (6) as `EnergyMeter.finish_step`)."""

from __future__ import annotations

from laelaps_dmc.mjx._jax import jnp


def simpson(y, dt):
    """`energy.simpson` along axis 0 (an odd number >= 3 of samples)."""
    return dt / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum(axis=0) + 2.0 * y[2:-1:2].sum(axis=0))


def step_energies(tau, qdot, dt, ratio, torque_constant, resistance):
    """Eq. (6) over (n + 1, 8) samples: (E_act, E_el, joint-acceleration integral), as `EnergyMeter.finish_step`."""
    tau_m, qdot_m = tau / ratio, qdot * ratio
    e_act = simpson(jnp.abs(tau_m * qdot_m).sum(axis=-1), dt)
    e_el = simpson(((tau_m / torque_constant) ** 2 * resistance).sum(axis=-1), dt)
    qdd = jnp.diff(qdot, axis=0) / dt
    return e_act, e_el, jnp.sum(qdd**2) * dt
