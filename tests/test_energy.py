"""Simpson's rule, eq. (6) energies and the Cost of Transport."""

import numpy as np
import pytest

from laelaps_dmc.control import energy
from laelaps_dmc.env import metrics


def test_simpson_is_exact_for_a_cubic():
    dt = 0.002
    t = np.arange(251) * dt
    y = 3 * t**3 - 2 * t**2 + 0.5 * t - 7
    exact = 0.75 * t[-1] ** 4 - 2 / 3 * t[-1] ** 3 + 0.25 * t[-1] ** 2 - 7 * t[-1]
    assert energy.simpson(y, dt) == pytest.approx(exact, rel=1e-12)
    # Not exact for a quartic: the rule is not a disguised sum.
    assert energy.simpson(t**4, dt) != pytest.approx(t[-1] ** 5 / 5, rel=1e-12)


def test_simpson_needs_an_odd_sample_count():
    with pytest.raises(ValueError, match="odd number"):
        energy.simpson(np.ones(4), 0.1)


def test_eq6_against_a_direct_loop():
    rng = np.random.default_rng(1)
    tau = rng.normal(0, 30, (251, 8))
    qdot = rng.normal(0, 3, (251, 8))
    ratio = np.array([79.15, 98.0] * 4)
    kt = np.array([0.05, 0.09] * 4)
    r = np.array([0.35, 0.6] * 4)
    e_act, e_el = energy.step_energies(tau, qdot, 0.002, ratio, kt, r)
    p_act = [sum(abs((tau[k, i] / ratio[i]) * (qdot[k, i] * ratio[i])) for i in range(8)) for k in range(251)]
    p_el = [sum((tau[k, i] / ratio[i] / kt[i]) ** 2 * r[i] for i in range(8)) for k in range(251)]
    w = np.ones(251)
    w[1:-1:2], w[2:-1:2] = 4, 2
    assert e_act == pytest.approx(0.002 / 3 * np.dot(w, p_act), rel=1e-12)
    assert e_el == pytest.approx(0.002 / 3 * np.dot(w, p_el), rel=1e-12)


def test_cost_of_transport():
    assert energy.cost_of_transport(392.4, 40.0, 1.0, gravity=9.81) == pytest.approx(1.0)
    # Undefined at zero or negative distance: the documented -1.0, never NaN; reports turn it into null.
    for distance in (0.0, -0.3, float("nan")):
        assert energy.cost_of_transport(10.0, 40.0, distance) == metrics.COT_UNDEFINED
    assert metrics.cost_of_transport_or_none(metrics.COT_UNDEFINED) is None
    assert metrics.cost_of_transport_or_none(1.25) == 1.25


def _meter(n=250, dt=0.002):
    # One actuator with n = 2, K_T = 0.5 N m/A, R = 2 ohm: easy numbers to integrate by hand.
    return energy.EnergyMeter(n, dt, ratio=[2.0], torque_constant=[0.5], resistance=[2.0])


def test_meter_integrates_a_known_power_curve():
    """tau = 3 N m held, qdot = omega t (a ramp): P_act = 3 omega t, P_el = (3 / 2 / 0.5)^2 2 = 18 W."""
    n, dt, omega = 250, 0.002, 4.0
    meter = _meter(n, dt)
    t = np.arange(n + 1) * dt
    for k in range(n):
        meter.record(k, [3.0], [omega * t[k]])
    step = meter.finish_step([omega * t[n]])
    duration = n * dt
    assert step.mechanical == pytest.approx(3.0 * omega * duration**2 / 2, rel=1e-12)  # Simpson is exact on a ramp
    assert step.electrical == pytest.approx(18.0 * duration, rel=1e-12)
    assert step.total == pytest.approx(step.mechanical + step.electrical)
    assert step.joint_accel_integral == pytest.approx(omega**2 * duration, rel=1e-9)  # qddot = omega throughout


def test_meter_accumulates_the_episode_and_resets():
    meter = _meter()
    for _ in range(3):
        for k in range(250):
            meter.record(k, [1.0], [1.0])
        meter.finish_step([1.0])
    # |tau qdot| = 1 W and (1 / 2 / 0.5)^2 2 = 2 W over 3 x 0.5 s.
    assert meter.episode_mechanical == pytest.approx(1.5) and meter.episode_electrical == pytest.approx(3.0)
    assert meter.episode_total == pytest.approx(4.5)
    assert meter.cost_of_transport(mass=1.0, distance=4.5 / energy.GRAVITY) == pytest.approx(1.0)
    meter.reset()
    assert meter.episode_total == 0.0 and not meter.tau.any()


def test_meter_refuses_an_odd_number_of_ticks():
    with pytest.raises(ValueError, match="ticks_per_step=5 must be even"):
        energy.EnergyMeter(5, 0.002, [1.0], [1.0], [1.0])
