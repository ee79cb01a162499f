"""the half-ellipse planner (eqs. 3-5) and the leg IK / FK through the parallelogram."""

import numpy as np
import pytest

from laelaps_dmc.control import kinematics
from laelaps_dmc.control.planner import TrotPlanner
from laelaps_dmc.env.robot import LEGS

RF, RH, LF, LH = (LEGS.index(leg) for leg in ("RF", "RH", "LF", "LH"))
X0, Y0, A = 0.01, -0.5, 0.05


def test_swing_matches_eq4_at_hand_computed_times():
    planner = TrotPlanner(T_sw=0.5, T_st=0.5, b=0.04)
    x, y, xdot, ydot, swing = planner.toe_targets(np.array(0.125), X0, Y0, A)
    # t_traj = 0.125 s: theta = pi/2 (cos(pi/4) + 1) = 2.681517 rad.
    assert swing[RF] and swing[LH]
    assert x[RF] == pytest.approx(-0.0348009468, abs=1e-9)
    assert y[RF] == pytest.approx(-0.4822393664, abs=1e-9)
    assert xdot[RF] == pytest.approx(0.1549363126, abs=1e-9)
    assert ydot[RF] == pytest.approx(0.2501277790, abs=1e-9)
    backward = TrotPlanner(dir_leg=1).toe_targets(np.array(0.125), X0, Y0, A)
    assert backward[0][RF] == pytest.approx(0.0548009468, abs=1e-9)


def test_stance_matches_eq5_and_swing_apex():
    planner = TrotPlanner()
    x, y, xdot, ydot, swing = planner.toe_targets(np.array(0.75), X0, Y0, A)
    # RF at t_traj = 0.75 s: stance, x = x0 + a - 0.25 s * V_st with V_st = 2a / T_st = 0.2 m/s.
    assert not swing[RF]
    assert x[RF] == pytest.approx(X0, abs=1e-12) and y[RF] == pytest.approx(Y0)
    assert xdot[RF] == pytest.approx(-0.2) and ydot[RF] == 0.0
    # RH at t_traj = 0.25 s: mid-swing, the apex of the half ellipse.
    assert swing[RH]
    assert x[RH] == pytest.approx(X0, abs=1e-12) and y[RH] == pytest.approx(Y0 + 0.04)


def test_continuous_at_phase_boundaries_and_periodic():
    planner = TrotPlanner()
    for boundary in (0.5, 1.0, 1.5, 2.0):
        before = planner.toe_targets(np.array(boundary - 1e-9), X0, Y0, A)
        after = planner.toe_targets(np.array(boundary + 1e-9), X0, Y0, A)
        np.testing.assert_allclose(before[0], after[0], atol=1e-8)
        np.testing.assert_allclose(before[1], after[1], atol=1e-8)
    t = np.linspace(0, 1, 101)
    np.testing.assert_allclose(planner.toe_targets(t, X0, Y0, A)[0], planner.toe_targets(t + 1.0, X0, Y0, A)[0],
                               atol=1e-12)


def test_diagonal_pairs_share_a_phase_half_a_period_apart():
    planner = TrotPlanner()
    t = np.linspace(0, 2, 401)
    x, y, *_ = planner.toe_targets(t, X0, Y0, A)
    np.testing.assert_array_equal(x[:, RF], x[:, LH])
    np.testing.assert_array_equal(x[:, RH], x[:, LF])
    shifted = planner.toe_targets(t + planner.T_step / 2, X0, Y0, A)
    np.testing.assert_allclose(shifted[0][:, RH], x[:, RF], atol=1e-12)
    np.testing.assert_allclose(shifted[1][:, RH], y[:, RF], atol=1e-12)


@pytest.mark.parametrize("swing_profile", ["ellipse", "speed_matched"])
def test_velocities_are_the_time_derivative(swing_profile):
    planner = TrotPlanner(swing_profile=swing_profile)
    t = np.linspace(0.01, 0.99, 50)
    h = 1e-6
    x, y, xdot, ydot, _ = planner.toe_targets(t, X0, Y0, A)
    xp, yp, *_ = planner.toe_targets(t + h, X0, Y0, A)
    xm, ym, *_ = planner.toe_targets(t - h, X0, Y0, A)
    np.testing.assert_allclose(xdot, (xp - xm) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(ydot, (yp - ym) / (2 * h), atol=1e-5)


def test_speed_matched_swing_meets_the_stance_at_its_velocity():
    ellipse, matched = TrotPlanner(), TrotPlanner(swing_profile="speed_matched")
    v_st = 2 * A / ellipse.T_st
    for dir_leg, sign in ((0, 1.0), (1, -1.0)):
        planner = TrotPlanner(swing_profile="speed_matched", dir_leg=dir_leg)
        for boundary in (0.5, 1.0, 1.5):  # RF's touchdown, liftoff, touchdown
            before = planner.toe_targets(np.array(boundary - 1e-9), X0, Y0, A)
            after = planner.toe_targets(np.array(boundary + 1e-9), X0, Y0, A)
            for k in range(4):  # x, y and both velocities are continuous: no velocity step for Kv to act on
                np.testing.assert_allclose(before[k], after[k], atol=1e-6)
        np.testing.assert_allclose(planner.toe_targets(np.array(1e-9), X0, Y0, A)[2][RF], -sign * v_st)
    # Eq. (4)'s swing steps by V_st at both ends; the speed-matched one has the same end points and clearance.
    assert ellipse.toe_targets(np.array(1e-9), X0, Y0, A)[2][RF] == pytest.approx(0.0, abs=1e-6)
    for t in (0.0, 0.25, 0.5 - 1e-9):
        e, m = ellipse.toe_targets(np.array(t), X0, Y0, A), matched.toe_targets(np.array(t), X0, Y0, A)
        assert m[0][RF] == pytest.approx(e[0][RF], abs=1e-8) and m[1][RF] == pytest.approx(e[1][RF], abs=1e-8)
    t = np.linspace(0.0, 2.0, 2001)
    stance = ~ellipse.toe_targets(t, X0, Y0, A)[4]
    for k in range(4):  # the stance is eq. (5)'s in both
        np.testing.assert_array_equal(matched.toe_targets(t, X0, Y0, A)[k][stance],
                                      ellipse.toe_targets(t, X0, Y0, A)[k][stance])
    # The toe overshoots backward by at most 0.096 v_st T_sw before it swings forward (the docstring's bound).
    assert matched.toe_targets(t, X0, Y0, A)[0][:, RF].min() >= X0 - A - 0.0963 * v_st * matched.T_sw


def test_bad_planner_parameters():
    with pytest.raises(ValueError, match="dir_leg=2"):
        TrotPlanner(dir_leg=2)
    with pytest.raises(ValueError, match="swing_profile='bezier'.*speed_matched"):
        TrotPlanner(swing_profile="bezier")
    with pytest.raises(ValueError, match="T_sw=0"):
        TrotPlanner(T_sw=0)


def test_ik_then_fk_returns_the_target():
    rng = np.random.default_rng(0)
    r_min, r_max = kinematics.reach_limits()
    r = rng.uniform(r_min + 1e-3, r_max - 1e-3, 500)
    angle = rng.uniform(-0.4, 0.4, 500)
    x, y = r * np.sin(angle), -r * np.cos(angle)
    q_hip, q_arm, clipped = kinematics.inverse(x, y)
    assert not clipped.any()
    assert np.all(q_arm - q_hip > 0)  # knee forward
    xf, yf = kinematics.forward(q_hip, q_arm)
    np.testing.assert_allclose(xf, x, atol=1e-12)
    np.testing.assert_allclose(yf, y, atol=1e-12)
    # Worked IK example (docs/sources.md, Leg geometry): toe 0.58 m below the hip.
    q_hip, q_arm, _ = kinematics.inverse(0.0, -0.58)
    assert q_hip == pytest.approx(-0.3075, abs=1e-4) and q_arm == pytest.approx(0.2179, abs=1e-4)


def test_unreachable_targets_are_projected_and_counted_never_nan():
    x = np.array([0.0, 0.3, 0.0, 0.0, 0.1])
    y = np.array([-0.7, -0.6, -0.2, 0.0, -0.5])
    q_hip, q_arm, clipped = kinematics.inverse(x, y)
    assert np.all(np.isfinite(q_hip)) and np.all(np.isfinite(q_arm))
    np.testing.assert_array_equal(clipped, [True, True, True, True, False])
    xf, yf = kinematics.forward(q_hip, q_arm)
    r_min, r_max = kinematics.reach_limits()
    r = np.hypot(xf, yf)
    assert np.all((r >= r_min - 1e-9) & (r <= r_max + 1e-9))
    # Projection keeps the direction from the hip.
    assert np.arctan2(xf[1], -yf[1]) == pytest.approx(np.arctan2(0.3, 0.6))


def test_joint_velocities_invert_the_jacobian():
    q_hip, q_arm = np.array([-0.4, 0.1]), np.array([0.4, 0.9])
    xdot, ydot = np.array([0.3, -0.1]), np.array([0.05, 0.2])
    qd_hip, qd_arm = kinematics.joint_velocities(q_hip, q_arm, xdot, ydot)
    h = 1e-7
    x1, y1 = kinematics.forward(q_hip + qd_hip * h, q_arm + qd_arm * h)
    x0, y0 = kinematics.forward(q_hip, q_arm)
    np.testing.assert_allclose((x1 - x0) / h, xdot, atol=1e-5)
    np.testing.assert_allclose((y1 - y0) / h, ydot, atol=1e-5)


def test_model_toe_site_matches_forward_kinematics():
    from dm_control import composer, mjcf
    from laelaps_dmc.env.robot import Laelaps
    robot = Laelaps()
    arena = composer.Arena()
    arena.attach(robot)
    physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
    q_hip, q_arm, _ = kinematics.inverse(np.array([0.05, -0.05, 0.0, 0.08]), np.array([-0.55, -0.5, -0.58, -0.47]))
    robot.set_leg_pose(physics, q_hip, q_arm)
    physics.forward()
    for i, (toe, hip) in enumerate(zip(robot.toe_sites, robot.hip_joints)):
        rel = physics.bind(toe).xpos - physics.bind(hip).xanchor
        xf, yf = kinematics.forward(q_hip[i], q_arm[i])
        assert rel[0] == pytest.approx(xf, abs=1e-6) and rel[2] == pytest.approx(yf, abs=1e-6)
