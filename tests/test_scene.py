"""assets/scene.xml: a plain MuJoCo user gets the suite's physics options and the home stance."""

import mujoco
import numpy as np
import pytest

from laelaps_dmc.control import controller
from laelaps_dmc.env import scene
from laelaps_dmc import suite
from laelaps_dmc.control.planner import TrotPlanner
from laelaps_dmc.env.robot import LEGS, asset_path

OPTION_FIELDS = ("timestep", "integrator", "cone", "solver", "iterations", "tolerance", "noslip_iterations")


@pytest.fixture(scope="module")
def plain():
    model = mujoco.MjModel.from_xml_path(asset_path("scene.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("task", ["trot_energy", "treadmill_trot_energy"])
def test_the_suite_simulates_with_the_scene_options(plain, task):
    model, _ = plain
    env = suite.load("laelaps", task)
    for field in OPTION_FIELDS:
        assert getattr(env.physics.model.opt, field) == getattr(model.opt, field), field
    assert model.opt.timestep == pytest.approx(0.0002) and model.opt.noslip_iterations == 0


def test_home_keyframe_is_the_planners_start_stance(plain):
    model, data = plain
    q_hip, q_arm, toe_y = controller.TrotController(
        TrotPlanner(), 2000.0, 40.0, np.ones(8), 0.002, 250).home_pose(controller.HOME_LEG_ACTION)
    for i, leg in enumerate(LEGS):
        q = {j: data.joint(f"{leg}_{j}").qpos[0] for j in ("hip", "knee_motor", "knee", "rod_pin", "ankle")}
        assert q["hip"] == pytest.approx(q_hip[i], abs=1e-12) and q["knee_motor"] == pytest.approx(q_arm[i], abs=1e-12)
        assert q["knee"] == pytest.approx(q_arm[i] - q_hip[i], abs=1e-12)  # the knee loop closes
        assert q["rod_pin"] == pytest.approx(q_hip[i] - q_arm[i], abs=1e-12) and q["ankle"] == 0.0
        assert data.site(f"{leg}_toe").xpos[2] == pytest.approx(0.002, abs=1e-9)  # toes 2 mm above the floor
    loop_gap = max(np.linalg.norm(data.site(f"{leg}_rod_end").xpos - data.site(f"{leg}_tibia_crank").xpos)
                   for leg in LEGS)
    assert loop_gap < 1e-3


def test_plain_mujoco_stands_from_home_without_control(plain):
    """Dropped from the home keyframe with zero torque, the robot settles onto the floor and nothing explodes."""
    model, _ = plain
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_step(model, data, 2500)  # 0.5 s
    assert np.all(np.isfinite(data.qpos)) and 0.1 < data.joint("root").qpos[2] < 0.6


def test_every_episode_starts_from_home():
    env = suite.load("laelaps", "trot", task_kwargs={"random": 3, "init_yaw_noise": 0.0})
    env.reset()
    trunk = env.physics.bind(env.task.robot.trunk).xpos
    assert trunk[2] == pytest.approx(scene.home_height())
    for name, value in scene.home_joint_positions().items():
        assert env.physics.named.data.qpos[f"laelaps/{name}"] == pytest.approx(value, abs=1e-12)
