"""benchmarks/gain_box.py: its events are physics (a soft loop lets the swinging toes drag, a stiff one saturates
the torques), measured against the default gains' own run."""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))
import gain_box  # noqa: E402


def test_events_are_counted_against_the_default_gains():
    gait = gain_box.gaits()["nominal"]
    base = gain_box.run(gain_box.DEFAULT, gait, seed=0, seconds=3.0)
    assert gain_box.failed(base, base) == []  # the default is the reference: never an event against itself
    assert 0.0 <= base["torque_limit_share"] < 0.5 and base["rms_tracking_error"] < 0.05
    soft = gain_box.run(np.array([200.0, 4.0, 200.0, 6.0]), gait, seed=0, seconds=3.0)  # a tenth of the defaults
    assert "swing_contact" in gain_box.failed(soft, base)  # the toes no longer lift: they drag through the swing
    assert soft["rms_tracking_error"] > 3 * base["rms_tracking_error"]
    stiff = gain_box.run(np.array([20000.0, 40.0, 20000.0, 60.0]), gait, seed=0, seconds=3.0)
    assert "torque_limit" in gain_box.failed(stiff, base) and stiff["torque_limit_share"] > 0.3


def test_the_standing_start_saturates_the_motors_and_the_trot_after_it_does_not(monkeypatch):
    gait = gain_box.gaits()["nominal"]
    steady = gain_box.run(gain_box.DEFAULT, gait, seed=0, seconds=3.0)
    assert steady["torque_limit_share"] == 0.0  # counted after the first gait cycle: the trot at the default gains
    from laelaps_dmc.env.config import TaskConfig
    monkeypatch.setattr(TaskConfig, "steady_tick", property(lambda self: 0))  # counted from the first tick
    whole = gain_box.run(gain_box.DEFAULT, gait, seed=0, seconds=3.0)
    assert whole["torque_limit_share"] > 0.01  # the settling from the standing start hits the limits
