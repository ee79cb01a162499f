"""The trot controller (planner eqs. 3-5, IK, 500 Hz PV law) on known inputs, without MuJoCo."""

import numpy as np
import pytest

from laelaps_dmc.control import controller, kinematics
from laelaps_dmc.control.planner import TrotPlanner

LIMIT = np.array([70.21, 109.76] * 4)


def _controller(**kwargs):
    return controller.TrotController(TrotPlanner(), kwargs.pop("kp", (2000.0, 2000.0)), kwargs.pop("kv", (40.0, 60.0)),
                                     LIMIT, pv_timestep=0.002, ticks_per_step=250,
                                     blend_ticks=kwargs.pop("blend_ticks", 0))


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


def _tick_jumps(ctl, actions):
    """|q_des| change [rad] from one tick to the next over consecutive steps of `actions`: (largest, largest
    across the step change from tick 249 to tick 250)."""
    jumps = np.abs(np.diff(np.concatenate([ctl.plan(250 * k, a).q_des for k, a in enumerate(actions)]), axis=0))
    return float(jumps.max()), float(jumps[249].max())


def test_a_blend_keeps_the_set_points_continuous_across_a_step_change():
    # Two different gaits back to back: at once, the targets jump by the gaits' difference at the step change;
    # blended over 50 ticks (0.1 s), the step change is a tick of the gait's own motion, and the largest tick is
    # the smoothstep's peak rate, 1.5 / 50 of the difference, on top of that motion.
    actions = [np.tile([0.02, -0.50, 0.05], 4), np.tile([-0.04, -0.56, 0.08], 4)]
    at_once, at_once_change = _tick_jumps(_controller(), actions)
    blended, blended_change = _tick_jumps(_controller(blend_ticks=50), actions)
    own_motion, _ = _tick_jumps(_controller(), [actions[1], actions[1]])
    assert at_once_change == at_once > 50 * own_motion
    assert blended_change <= own_motion
    assert blended <= 1.5 / 50 * at_once + own_motion
    # The blend ends at the new gait: from tick 50 on the targets are the unblended ones.
    ctl, plain = _controller(blend_ticks=50), _controller()
    ctl.plan(0, actions[0])
    np.testing.assert_allclose(ctl.plan(250, actions[1]).q_des[50:], plain.plan(250, actions[1]).q_des[50:],
                               atol=1e-12)
    # The velocity targets are the blended positions' derivative (finite differences over the blend).
    ctl.reset()
    ctl.plan(0, actions[0])
    blend = ctl.plan(250, actions[1])
    fd = (blend.q_des[2:50] - blend.q_des[1:49]) / 0.002
    np.testing.assert_allclose(0.5 * (blend.qdot_des[1:49] + blend.qdot_des[2:50]), fd, atol=0.05)


def test_a_blend_moves_the_gains_and_leaves_a_constant_action_alone():
    action = np.tile([0.0, -0.52, 0.06], 4)
    ctl = _controller(blend_ticks=50)
    ctl.plan(0, action)
    ctl.set_gains((1000.0, 600.0), (70.0, 75.0))
    targets = ctl.plan(250, action)
    assert targets.kp[0, 0] == 2000.0 and targets.kp[-1, 0] == 1000.0 and targets.kv[-1, 1] == 75.0
    assert np.all(np.diff(targets.kp[:, 0]) <= 0)  # monotone from the old stiffness to the new
    q, qdot = targets.q_des[25] - 0.001, targets.qdot_des[25]
    np.testing.assert_allclose(ctl.torque(targets, 25, q, qdot)[0], targets.kp[25, 0] * 0.001)
    # The same action and gains again: no blend at all, bit for bit the plain controller's targets.
    again, plain = ctl.plan(500, action), _controller(kp=(1000.0, 600.0), kv=(70.0, 75.0)).plan(500, action)
    assert again.kp is None
    np.testing.assert_array_equal(again.q_des, plain.q_des)
    # After a reset (an episode's start) the first action acts at once.
    ctl.reset()
    assert ctl.plan(0, np.tile([0.02, -0.50, 0.05], 4)).kp is None
    with pytest.raises(ValueError, match="blend_ticks=300"):
        _controller(blend_ticks=300)


def test_swing_phase_gains_act_on_the_legs_in_swing_and_the_others_in_stance():
    action = np.tile([0.0, -0.52, 0.06], 4)
    ctl = _controller(kp=(2000.0, 600.0), kv=(68.0, 76.0))
    ctl.set_gains((2000.0, 600.0), (68.0, 76.0), kp_swing=(1500.0, 700.0), kv_swing=(45.0, 80.0))
    targets = ctl.plan(0, action)
    t = np.arange(250) * 0.002
    swing = ctl.planner.toe_targets(t, *action.reshape(4, 3).T)[4]  # (ticks, 4)
    assert swing.any() and (~swing).any()
    for leg in range(4):
        hip, knee = 2 * leg, 2 * leg + 1
        np.testing.assert_array_equal(targets.kv[:, hip], np.where(swing[:, leg], 45.0, 68.0))
        np.testing.assert_array_equal(targets.kp[:, knee], np.where(swing[:, leg], 700.0, 600.0))
    # Equal sets in both phases: the torques of the one-set controller, bit for bit.
    same = _controller(kp=(2000.0, 600.0), kv=(68.0, 76.0))
    same.set_gains((2000.0, 600.0), (68.0, 76.0), kp_swing=(2000.0, 600.0), kv_swing=(68.0, 76.0))
    one_set = _controller(kp=(2000.0, 600.0), kv=(68.0, 76.0))
    a, b = same.plan(0, action), one_set.plan(0, action)
    q, qdot = a.q_des[100] - 0.01, a.qdot_des[100] + 0.3
    np.testing.assert_array_equal(same.torque(a, 100, q, qdot), one_set.torque(b, 100, q, qdot))
    with pytest.raises(ValueError, match="both kp_swing and kv_swing"):
        ctl.set_gains((2000.0, 600.0), (68.0, 76.0), kp_swing=(1500.0, 700.0))
    with pytest.raises(ValueError, match="PV gains"):
        ctl.set_gains((2000.0, 600.0), (68.0, 76.0), kp_swing=(1500.0, 700.0), kv_swing=(-1.0, 80.0))


def test_a_blend_moves_swing_phase_gains_from_the_last_steps_schedule_to_the_new_one():
    action = np.tile([0.0, -0.52, 0.06], 4)
    ctl = _controller(kp=(2000.0, 600.0), kv=(68.0, 76.0), blend_ticks=50)
    ctl.plan(0, action)  # one set in both phases
    ctl.set_gains((2000.0, 600.0), (68.0, 76.0), kp_swing=(2000.0, 600.0), kv_swing=(45.0, 76.0))
    targets = ctl.plan(250, action)
    swing = ctl.planner.toe_targets((250 + np.arange(250)) * 0.002, *action.reshape(4, 3).T)[4]
    assert targets.kv[0, 0] == 68.0  # the blend starts at the last step's gains
    late = np.arange(250) >= 50  # after the blend: the new schedule
    np.testing.assert_array_equal(targets.kv[late, 0], np.where(swing[late, 0], 45.0, 68.0))
    assert np.all(targets.kv[:, 0] >= 45.0) and np.all(targets.kv[:, 0] <= 68.0)
