"""Issue 3: Simpson's rule, eq. (6) energies and the Cost of Transport."""

import numpy as np
import pytest

from laelaps_dmc import energy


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
    assert np.isnan(energy.cost_of_transport(10.0, 40.0, 0.0))
