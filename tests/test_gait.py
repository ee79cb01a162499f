"""Contact-pattern analysis: the measures on known patterns, the sampler on the real model, the nominal gait trots."""

import json

import numpy as np
import pytest

from laelaps_dmc import gait, suite
from laelaps_dmc.control.controller import NOMINAL_LEG_ACTION
from laelaps_dmc.env.robot import LEGS

#: The nominal action before the nominal-gait study: its hind legs touch down about a quarter cycle ahead of the fore legs.
OLD_NOMINAL_LEG_ACTION = (-0.04, -0.52, 0.06)


def _pattern(rows):
    """(n, 4) bool in LEGS order from dicts of the legs that are down."""
    return np.array([[leg in row for leg in LEGS] for row in rows], bool)


def test_measures_on_an_ideal_trot_and_a_pace():
    trot = _pattern([{"RF", "LH"}] * 5 + [{"LF", "RH"}] * 5)
    p = gait.contact_pattern(trot)
    assert p["diagonal_agreement"] == p["both_pairs_agreement"] == 1.0
    assert p["lateral_support"] == 0.0
    assert p["duty_factor"] == {leg: 0.5 for leg in LEGS}

    pace = _pattern([{"RF", "RH"}] * 5 + [{"LF", "LH"}] * 5)
    p = gait.contact_pattern(pace)
    assert p["diagonal_agreement"] == 0.0 and p["lateral_support"] == 1.0


def test_one_pair_out_of_step_lowers_the_worse_pair_and_both_at_once():
    # RF+LH in step; LH lifts one sample late at each of the two changes out of 10 samples.
    c = _pattern([{"RF", "LH"}] * 4 + [{"LH", "LF", "RH"}] + [{"LF", "RH"}] * 5)
    p = gait.contact_pattern(c)
    assert p["pair_agreement"] == {"RF+LH": 0.9, "LF+RH": 1.0}
    assert p["diagonal_agreement"] == 0.9 and p["both_pairs_agreement"] == 0.9


def test_contact_pattern_refuses_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        gait.contact_pattern(np.zeros((10, 3), bool))
    with pytest.raises(ValueError, match="shape"):
        gait.contact_pattern(np.zeros((0, 4), bool))


def test_sampler_takes_one_sample_per_control_tick_and_sees_the_standing_toes():
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0})
    times, contacts, record = gait.record_contacts(env, lambda obs: env.task.nominal_action, seconds=1.0)
    assert len(times) == 500 and record is None
    np.testing.assert_allclose(np.diff(times), env.task.pv_timestep, atol=1e-9)
    assert contacts[:25].all(axis=1).any()  # standing start: all four toes down within 50 ms
    duty = contacts.mean(axis=0)
    assert np.all((duty > 0.3) & (duty < 0.9)), duty  # and in the first gait cycle every leg swings


def test_the_nominal_action_trots_and_the_old_one_did_not(tmp_path):
    """each diagonal pair shares its contact state >= 75 % of t in (1, 5] s (the old nominal: ~49 %)."""
    new = gait.analyse("trot_energy", "nominal", seed=0)
    assert new["samples"] == 2000
    assert new["diagonal_agreement"] >= 0.75, new
    path = tmp_path / "old.json"
    path.write_text(json.dumps({"action": list(OLD_NOMINAL_LEG_ACTION) * 4}))
    old = gait.analyse("trot_energy", f"constant:{path}", seed=0)
    assert old["diagonal_agreement"] < 0.6, old
    assert not np.allclose(NOMINAL_LEG_ACTION, OLD_NOMINAL_LEG_ACTION)


def test_analyse_refuses_a_window_the_episode_does_not_reach():
    with pytest.raises(ValueError, match="window"):
        gait.analyse("trot_energy", "nominal", seed=0, window=(2.0, 1.0))
    with pytest.raises(ValueError, match="before the window"):
        gait.analyse("trot_energy", "nominal", seed=0, window=(0.0, 2.0), task_kwargs={"time_limit": 1.0})
