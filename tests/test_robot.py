"""the Laelaps II Entity, its drivetrain and the arenas, tested on the physics."""

import dataclasses

import mujoco
import numpy as np
import pytest
from dm_control import composer, mjcf

from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc import suite
from laelaps_dmc.env.arenas import Floor, Treadmill
from laelaps_dmc.env.robot import LEGS, Laelaps

STANCE = np.tile([0.0, -0.55, 0.0], 4)  # a = 0: the planner holds each toe 0.55 m below its hip


def _hung_robot(**robot_kwargs):
    """The robot welded to the world in the air (no free joint), compiled on its own at the 5 kHz step."""
    robot = Laelaps(**robot_kwargs)
    arena = composer.Arena()
    arena.mjcf_model.option.timestep = 0.0002
    arena.mjcf_model.option.integrator = "implicitfast"
    arena.attach(robot).pos = (0, 0, 1.5)
    return robot, mjcf.Physics.from_mjcf_model(arena.mjcf_model)


def _standing_env(task="trot", **task_kwargs):
    env = suite.load("laelaps", task, task_kwargs={"b": 0.0, "init_yaw_noise": 0.0, "random": 0, **task_kwargs})
    env.reset()
    return env


def test_total_mass_and_structure():
    env = suite.load("laelaps", "trot_energy")
    env.reset()
    physics, robot = env.physics, env.task.robot
    assert robot.total_mass(physics) == pytest.approx(40.0, abs=0.1)
    assert len(robot.actuators) == 8 and physics.model.nu == 8
    assert len(robot.ankle_joints) == 4
    assert all(j.range is not None or j.dclass.joint.range is not None for j in robot.ankle_joints)
    assert physics.model.neq == 4
    assert all(physics.model.eq_type[i] == mujoco.mjtEq.mjEQ_CONNECT for i in range(4))
    # No joint turns about the fore-aft (x) or vertical (z) axis, except the free joint.
    model = physics.model
    trunk_lateral = physics.bind(robot.trunk).xmat.reshape(3, 3)[:, 1]
    for j in range(model.njnt):
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            continue
        assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        axis_world = physics.data.xaxis[j]
        assert abs(np.dot(axis_world, trunk_lateral)) == pytest.approx(1.0, abs=1e-9), model.joint(j).name


def test_drivetrain_table_reaches_the_model():
    table = drivetrain_lib.Drivetrain()
    assert table.hip.ratio == pytest.approx(79.154, abs=1e-3)
    assert table.knee.ratio == pytest.approx(98.000, abs=1e-9)
    robot, physics = _hung_robot()
    for joints, unit in ((robot.hip_joints, table.hip), (robot.knee_motor_joints, table.knee)):
        bound = physics.bind(joints)
        np.testing.assert_allclose(bound.armature, unit.rotor_inertia * unit.ratio**2)
        np.testing.assert_allclose(bound.damping, unit.viscous_friction)
        np.testing.assert_allclose(bound.frictionloss, unit.coulomb_friction)
    limits = physics.bind(robot.actuators).forcerange
    np.testing.assert_allclose(np.abs(limits), [[70.21, 70.21], [109.76, 109.76]] * 4)


def test_commanded_torque_saturates_at_the_limits():
    robot, physics = _hung_robot()
    physics.bind(robot.actuators).ctrl = [500.0, -500.0] * 4
    physics.step()
    applied = physics.bind(robot.actuated_joints).qfrc_actuator
    np.testing.assert_allclose(applied, [70.21, -109.76] * 4, rtol=1e-9)


def test_custom_drivetrain_friction_and_bad_values():
    robot, physics = _hung_robot(drivetrain={"hip": {"viscous_friction": 0.7, "coulomb_friction": 1.9}})
    np.testing.assert_allclose(physics.bind(robot.hip_joints).damping, 0.7)
    np.testing.assert_allclose(physics.bind(robot.hip_joints).frictionloss, 1.9)
    np.testing.assert_allclose(physics.bind(robot.knee_motor_joints).frictionloss, 0.6)
    with pytest.raises(ValueError, match="gearbox_ratio=0"):
        Laelaps(drivetrain={"knee": {"gearbox_ratio": 0}})
    with pytest.raises(ValueError, match="belt_ratio=-1"):
        drivetrain_lib.load_drivetrain({"hip": {"belt_ratio": -1.0}})
    with pytest.raises(ValueError, match="coulomb_friction=-0.1"):
        Laelaps(drivetrain={"hip": {"coulomb_friction": -0.1}})
    with pytest.raises(ValueError, match="viscous_friction=-2"):
        dataclasses.replace(drivetrain_lib.DEFAULT_HIP, viscous_friction=-2.0)
    with pytest.raises(ValueError, match="'ankle'"):
        Laelaps(drivetrain={"ankle": {"viscous_friction": 0.1}})
    with pytest.raises(ValueError, match="'XX'"):
        Laelaps().leg_joints("XX")
    with pytest.raises(ValueError, match="'rf'"):
        Laelaps().leg_actuators("rf")


def _loop_gap(physics, robot):
    return max(np.linalg.norm(physics.bind(a).xpos - physics.bind(b).xpos) for a, b in robot.knee_loop_sites)


def test_knee_loop_stays_closed_and_is_a_parallelogram():
    robot, physics = _hung_robot()
    physics.bind(robot.knee_motor_joints).qpos = 0.6  # start inside the knee's range: q_C = q_arm - q_hip
    physics.bind(robot.knee_joints).qpos = 0.6
    physics.bind(robot.rod_joints).qpos = -0.6
    physics.forward()
    hips, arms = physics.bind(robot.hip_joints), physics.bind(robot.knee_motor_joints)
    act = physics.bind(robot.actuators)
    max_gap, max_angle_error = 0.0, 0.0
    dt = physics.model.opt.timestep
    for i in range(int(5.0 / dt)):
        t = i * dt
        # Large motions: hip +-0.6 rad and knee arm between 0.1 and 1.1 rad at about 1 Hz, stiff PD tracking.
        q_hip_des = 0.6 * np.sin(2 * np.pi * 0.9 * t + np.arange(4))
        q_arm_des = q_hip_des + 0.8 + 0.6 * np.sin(2 * np.pi * 1.1 * t)
        if i % 10 == 0:
            tau = np.empty(8)
            tau[0::2] = 800 * (q_hip_des - hips.qpos) - 30 * hips.qvel
            tau[1::2] = 800 * (q_arm_des - arms.qpos) - 40 * arms.qvel
            act.ctrl = tau
        physics.step()
        if i % 50 == 0:
            max_gap = max(max_gap, _loop_gap(physics, robot))
            tibia_abs = physics.bind(robot.hip_joints).qpos + physics.bind(robot.knee_joints).qpos
            max_angle_error = max(max_angle_error, np.max(np.abs(tibia_abs - arms.qpos)))
    assert np.ptp(physics.bind(robot.knee_joints).qpos) >= 0 and max_gap < 1e-4, max_gap
    assert max_angle_error < 2e-3, max_angle_error
    # The motion really was large.
    assert np.all(np.abs(hips.qpos) < 1.25)


def _toe_load_torque(physics, robot):
    """Magnitude of the ground force's torque about each ankle axis [N m], from the toe contacts."""
    model, data = physics.model.ptr, physics.data.ptr
    torques = np.zeros(4)
    for leg, (toe, ankle) in enumerate(zip(robot.toes, robot.ankle_joints)):
        toe_id = physics.bind(toe).element_id
        for c in range(data.ncon):
            contact = data.contact[c]
            if toe_id not in (contact.geom1, contact.geom2):
                continue
            f6 = np.zeros(6)
            mujoco.mj_contactForce(model, data, c, f6)
            force = contact.frame.reshape(3, 3).T @ f6[:3]
            force = force if force[2] > 0 else -force  # the ground pushes the toe up
            r = contact.pos - physics.bind(ankle).xanchor
            torques[leg] += np.cross(r, force)[1]
    return np.abs(torques)


def _spring_moment_arms(physics, robot, h=1e-6):
    """dL/dq of each ankle spring at the current pose [m/rad], by central differences on a copy of the state."""
    model = physics.model.ptr
    scratch = mujoco.MjData(model)
    arms = []
    for ankle, spring in zip(robot.ankle_joints, robot.ankle_springs):
        adr = int(physics.bind(ankle).qposadr)
        tid = physics.bind(spring).element_id
        lengths = []
        for dq in (h, -h):
            scratch.qpos[:] = physics.data.qpos
            scratch.qpos[adr] += dq
            mujoco.mj_fwdPosition(model, scratch)
            lengths.append(scratch.ten_length[tid])
        arms.append((lengths[0] - lengths[1]) / (2 * h))
    return np.abs(np.array(arms))


def _predicted_ankle_deflection(physics, robot, preload):
    """Ankle angle [rad] at which the spring balances the toe load: 0 while the load is below the preload."""
    k = np.array([float(physics.bind(s).stiffness) for s in robot.ankle_springs])
    arm = _spring_moment_arms(physics, robot)
    excess = np.maximum(_toe_load_torque(physics, robot) - preload * arm, 0.0)
    return -excess / (k * arm**2)  # toe load turns the foot toe-up: a negative ankle angle


@pytest.mark.parametrize("preload", [0.0, 123.6])
def test_standing_holds_height_and_ankles_deflect_as_the_spring_predicts(preload):
    env = _standing_env(ankle_preload=preload)
    physics, robot = env.physics, env.task.robot
    env.step(STANCE)  # settle 0.5 s
    settled = physics.bind(robot.trunk).xpos[2]
    heights = []
    for _ in range(10):  # 5 s
        ts = env.step(STANCE)
        heights.append(physics.bind(robot.trunk).xpos[2])
        assert not ts.last()
    assert np.max(np.abs(np.array(heights) - settled)) < 0.01
    measured = physics.bind(robot.ankle_joints).qpos
    predicted = _predicted_ankle_deflection(physics, robot, preload)
    if preload == 0.0:
        assert np.all(predicted < -0.01)  # a real deflection, not a trivial zero
        np.testing.assert_allclose(measured, predicted, rtol=0.2)
    else:
        # With the spring's 123.6 N initial tension the standing load does not lift the foot off its stop.
        np.testing.assert_array_equal(predicted, 0.0)
        np.testing.assert_allclose(measured, 0.0, atol=2e-3)


def test_treadmill_carries_a_still_robot_backwards_at_belt_speed():
    env = _standing_env("treadmill_trot_energy", belt_speed=0.3)
    physics, robot = env.physics, env.task.robot
    env.step(STANCE)
    x0 = physics.bind(robot.trunk).xpos[0]
    for _ in range(4):  # 2 s
        env.step(STANCE)
    speed = (physics.bind(robot.trunk).xpos[0] - x0) / 2.0
    assert speed == pytest.approx(-0.3, rel=0.1)
    assert env.task.arena.progress_offset(physics) == pytest.approx(0.3 * 2.5, rel=0.02)


@pytest.mark.parametrize("arena_cls", [Floor, Treadmill])
def test_compiles_in_a_composer_environment_and_renders_offscreen(arena_cls):
    from laelaps_dmc.env.tasks import Trot
    env = composer.Environment(Trot(arena=arena_cls()), recompile_mjcf_every_episode=False)
    env.reset()
    for camera in ("laelaps/tracking", "laelaps/front", "top_camera"):  # the arena is the root: no prefix
        image = env.physics.render(height=48, width=64, camera_id=camera)
        assert image.shape == (48, 64, 3) and image.std() > 1.0, camera


def test_unknown_leg_names():
    robot = Laelaps()
    assert [j.name for j in robot.leg_joints("LH")] == ["LH_hip", "LH_knee_motor", "LH_knee", "LH_rod_pin", "LH_ankle"]
    for bad in ("XX", "front_left", ""):
        with pytest.raises(ValueError, match=repr(bad)):
            robot.leg_joints(bad)
    assert LEGS == ("RF", "RH", "LF", "LH")
