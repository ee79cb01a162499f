"""The trot controller (planner eqs. 3-5, IK, 500 Hz PV law) on known inputs, without MuJoCo."""

import numpy as np
import pytest

from laelaps_dmc.control import controller, kinematics
from laelaps_dmc.control.planner import TrotPlanner

LIMIT = np.array([70.21, 109.76] * 4)


def _controller(**kwargs):
    return controller.TrotController(TrotPlanner(), kwargs.pop("kp", (2000.0, 2000.0)), kwargs.pop("kv", (40.0, 60.0)),
                                     LIMIT, pv_timestep=0.002, ticks_per_step=250)


def test_pv_law_on_known_numbers():
    tau = controller.pv_torque(q_des=0.1, qdot_des=1.0, q=0.05, qdot=0.5, kp=2000.0, kv=40.0, torque_limit=200.0)
    assert tau == pytest.approx(2000 * 0.05 + 40 * 0.5)
    # Saturation at the drivetrain's limit, both signs.
    tau = controller.pv_torque(np.array([1.0, -1.0]), 0.0, 0.0, 0.0, 2000.0, 0.0, np.array([70.21, 109.76]))
    np.testing.assert_allclose(tau, [70.21, -109.76])


def test_targets_follow_the_planner_through_the_inverse_kinematics():
    ctl = _controller()
    action = np.tile([0.02, -0.50, 0.05], 4)
    targets = ctl.plan(tick_count=0, action=action)
    assert targets.q_des.shape == targets.qdot_des.shape == (250, 8) and targets.ik_clipped == 0
    t = np.arange(250) * 0.002
    tx, ty, txd, tyd, _ = TrotPlanner().toe_targets(t, *action.reshape(4, 3).T)
    x, y = kinematics.forward(targets.q_des[:, 0::2], targets.q_des[:, 1::2])
    np.testing.assert_allclose(x, tx, atol=1e-9)
    np.testing.assert_allclose(y, ty, atol=1e-9)
    # The velocity targets are the toe velocities mapped through the Jacobian: check by finite differences.
    q_next = ctl.plan(tick_count=1, action=action).q_des
    np.testing.assert_allclose((q_next[:-1] - targets.q_des[:-1]) / 0.002, targets.qdot_des[:-1], atol=0.05)


def test_step_targets_continue_the_planner_clock():
    ctl = _controller()
    action = np.tile([0.0, -0.52, 0.06], 4)
    first, second = ctl.plan(0, action), ctl.plan(250, action)
    np.testing.assert_allclose(second.q_des, ctl.plan(250 + 500, action).q_des, atol=1e-12)  # period 1 s
    assert not np.allclose(first.q_des, second.q_des)  # half a period later: the diagonal pairs swap


def test_torque_at_a_tick_uses_that_ticks_targets():
    ctl = _controller()
    targets = ctl.plan(0, np.tile([0.0, -0.52, 0.06], 4))
    q, qdot = targets.q_des[10] - 0.001, targets.qdot_des[10]
    np.testing.assert_allclose(ctl.torque(targets, 10, q, qdot), 2000.0 * 0.001)


def test_unreachable_targets_are_projected_and_counted():
    ctl = _controller()
    targets = ctl.plan(0, np.tile([0.10, -0.58, 0.10], 4))  # toe beyond the 0.598 m reach at the ellipse ends
    assert targets.ik_clipped > 0 and np.all(np.isfinite(targets.q_des)) and np.all(np.isfinite(targets.qdot_des))


def test_action_validation_names_bad_entries_and_clips():
    with pytest.raises(ValueError, match="LF/a=nan"):
        controller.validate_action(np.r_[np.zeros(8), np.nan, 0, 0, 0] + np.tile([0, -0.5, 0], 4))
    clipped = controller.validate_action(np.tile([1.0, -2.0, 0.05], 4))
    np.testing.assert_allclose(clipped[:3], [0.10, -0.58, 0.05])


def test_bad_gains_are_refused():
    with pytest.raises(ValueError, match="PV gains"):
        _controller(kp=(0.0, 2000.0))
