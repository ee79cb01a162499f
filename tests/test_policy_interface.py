"""A policy runs only at the agent step, action layout and observation it was trained with
(`policy.INTERFACE_KWARGS`): refused elsewhere with the task arguments that fit, carried into every condition of the
robustness benchmark, and written into the ONNX file for the robot."""

import numpy as np
import pytest
import torch
from absl import flags

from laelaps_dmc import cli, evaluate, robustness, suite
from laelaps_dmc.control.legs import ACTUATOR_JOINT_TYPES
from laelaps_dmc.learning import policy as policy_lib

ACTION_LOW, ACTION_HIGH = [-0.10, -0.58, 0.0] * 4, [0.10, -0.45, 0.10] * 4


def _policy_file(tmp_path, task_kwargs, name="policy.pt"):
    """A policy.pt with random weights, written as `train` writes one, trained (its config says) with
    `task_kwargs`."""
    torch.manual_seed(0)
    sizes = [90, 16, 24]
    layers = [{"weight": torch.randn(o, i) / np.sqrt(i), "bias": torch.zeros(o)} for i, o in zip(sizes[:-1], sizes[1:])]
    data = policy_lib.policy_data(
        task_name="terrain_trot_energy", obs_dim=90, action_dim=12, observation_keys=[], action_low=ACTION_LOW,
        action_high=ACTION_HIGH, actor_mlp=policy_lib.build_mlp(layers, "tanh"), hidden_sizes=[16],
        activation="tanh", config={"task_kwargs": dict(task_kwargs)}, step=1)
    path = tmp_path / name
    torch.save(data, path)
    return str(path)


def test_a_policy_trained_at_a_shorter_agent_step_is_refused_at_the_papers_and_acts_at_its_own(tmp_path):
    path = _policy_file(tmp_path, {"control_timestep": 0.1, "privileged_state": True, "imu_noise": 1.0})
    assert policy_lib.interface_kwargs(path) == {"control_timestep": 0.1}  # the world's arguments are not its own
    paper = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0})
    with pytest.raises(ValueError, match=r"control_timestep=0\.5 \(trained with 0\.1\).*\"control_timestep\": 0\.1"):
        policy_lib.make_policy(path, paper)
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0, "control_timestep": 0.1})
    act = policy_lib.make_policy(path, env)
    ts = env.reset()
    env.step(act(ts.observation))
    assert env.physics.time() == pytest.approx(0.1)  # one agent step of the policy's own length
    # A policy trained at the defaults fits the paper's task and no other agent step.
    default = _policy_file(tmp_path, {}, "default.pt")
    assert policy_lib.interface_kwargs(default) == {}
    policy_lib.make_policy(default, paper)
    with pytest.raises(ValueError, match="control_timestep"):
        policy_lib.make_policy(default, env)


def test_evaluate_refuses_the_mismatch_before_any_episode_with_the_arguments_to_pass(tmp_path):
    path = _policy_file(tmp_path, {"control_timestep": 0.1})
    fv = flags.FlagValues()
    evaluate.define_flags(fv)
    fv(["evaluate", "--policy", f"nominal,{path}"])
    with pytest.raises(cli.FlagError, match=r"--policy entry .*policy\.pt.*\"control_timestep\": 0\.1"):
        evaluate.check_flags(fv)
    fv = flags.FlagValues()
    evaluate.define_flags(fv)
    fv(["evaluate", "--policy", f"nominal,{path}", "--task_kwargs", '{"control_timestep": 0.1}'])
    evaluate.check_flags(fv)  # the constant policy runs at any agent step; the learned one at its own


def test_every_condition_of_the_benchmark_runs_a_policy_at_its_own_agent_step(tmp_path):
    path = _policy_file(tmp_path, {"control_timestep": 0.1, "imu_noise": 1.0})
    calls = []

    def fake_evaluate(task, spec, episodes, seed, task_kwargs, *args, **kwargs):
        calls.append((spec, task, dict(task_kwargs)))
        record = {"seed": seed, "success": True, "fallen": False, "cost_of_transport": 1.0, "max_abs_yaw": 0.0}
        summary = {k: {"mean": float(v), "episodes": 1} for k, v in record.items() if k != "seed"}
        return {"episodes": [record], "seeds": [seed], "replicates": 1, "perturbation": 0.0, "summary": summary,
                "ci95": {}}

    conditions = ["flat", "slope_-8deg", "rough_6cm"]
    results = robustness.run_suite(fake_evaluate, ["nominal", path], ["nominal", "learned"], conditions, 1, 100,
                                   task_kwargs={"action_blend": 0.02})
    for spec, task, kwargs in calls:
        own = robustness.CONDITIONS[next(n for n in conditions if robustness.CONDITIONS[n].task == task)].task_kwargs
        assert {k: kwargs[k] for k in own} == dict(own) and kwargs["action_blend"] == 0.02
        assert kwargs.get("control_timestep") == (0.1 if spec == path else None)  # the learned one's, not imu_noise
        assert "imu_noise" not in kwargs
    assert results[1]["conditions"]["rough_6cm"]["task_kwargs"] == {"amplitude": 0.06, "control_timestep": 0.1,
                                                                    "action_blend": 0.02}
    with pytest.raises(ValueError, match=r"\['slope'\] are set by the conditions"):
        robustness.run_suite(fake_evaluate, ["nominal"], ["nominal"], conditions, 1, 100, task_kwargs={"slope": 2.0})


def test_the_onnx_file_tells_the_robot_its_agent_step_and_is_refused_at_another(tmp_path):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    import json

    from laelaps_dmc import export
    onnx_path = str(tmp_path / "policy.onnx")
    export.export(_policy_file(tmp_path, {"control_timestep": 0.1}), onnx_path)
    meta = policy_lib._onnx_session(onnx_path).get_modelmeta().custom_metadata_map
    assert json.loads(meta["interface"]) == {"leg_groups": "leg", "gains_in_action": False, "phase_gains": False,
                                             "control_timestep": 0.1, "action_blend": 0.0,
                                             "history": 10, "observation_period": 0.05, "step_progress": False,
                                             "observe_last_action": False}
    assert robustness.policy_task_kwargs(onnx_path) == {"control_timestep": 0.1}
    with pytest.raises(ValueError, match="control_timestep"):
        policy_lib.make_policy(onnx_path, suite.load("laelaps", "trot_energy", task_kwargs={"random": 0}))
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0, "control_timestep": 0.1})
    act = policy_lib.make_policy(onnx_path, env)
    assert act(env.reset().observation).shape == (12,)


def _gains_policy_file(tmp_path):
    """A random-weight policy.pt of trot_energy_gains: the gait's 12 numbers, then the 4 PV gains."""
    from laelaps_dmc.control.controller import GAIN_LOWER, GAIN_UPPER
    torch.manual_seed(0)
    sizes = [90, 16, 32]
    layers = [{"weight": torch.randn(o, i) / np.sqrt(i), "bias": torch.zeros(o)} for i, o in zip(sizes[:-1], sizes[1:])]
    data = policy_lib.policy_data(
        task_name="trot_energy_gains", obs_dim=90, action_dim=16, observation_keys=[],
        action_low=ACTION_LOW + list(GAIN_LOWER), action_high=ACTION_HIGH + list(GAIN_UPPER),
        actor_mlp=policy_lib.build_mlp(layers, "tanh"), hidden_sizes=[16], activation="tanh",
        config={"task_kwargs": {"action_blend": 0.1}}, step=1)
    path = tmp_path / "gains.pt"
    torch.save(data, path)
    return str(path)


def test_a_gains_policy_carries_its_gains_into_every_condition_and_sets_them_there(tmp_path):
    path = _gains_policy_file(tmp_path)
    # The task's name fixes the gains; the ramp between its actions is its training run's.
    assert policy_lib.interface_kwargs(path) == {"gains_in_action": True, "action_blend": 0.1}
    # The gait tuned with its gains (constant:) brings them too; the one at the default gains brings nothing.
    assert policy_lib.interface_kwargs("constant:agents/tuned_gait_gains/gait.json") == {"gains_in_action": True}
    assert policy_lib.interface_kwargs("constant:agents/tuned_gait_gains/phase_gait.json") == {
        "gains_in_action": True, "phase_gains": True}
    assert policy_lib.interface_kwargs("constant:agents/tuned_gait/gait.json") == {}
    with pytest.raises(ValueError, match=r"gains_in_action=False \(trained with True\).*\"gains_in_action\": true"):
        policy_lib.make_policy(path, suite.load("laelaps", "slope_trot_energy", task_kwargs={"random": 0}))
    with pytest.raises(ValueError, match=r"action_blend=0\.0 \(trained with 0\.1\); .*\{\"action_blend\": 0\.1\}"):
        policy_lib.make_policy(path, suite.load("laelaps", "slope_trot_energy",
                                                task_kwargs={"random": 0, "gains_in_action": True}))
    # On a slope with the gains in the action, the policy's gains are the controller's.
    env = suite.load("laelaps", "slope_trot_energy", task_kwargs={"random": 0, "slope": -8.0,
                                                                  "gains_in_action": True, "action_blend": 0.1})
    act = policy_lib.make_policy(path, env)
    action = act(env.reset().observation)
    env.step(action)
    kp_hip, kv_hip, kp_knee, kv_knee = action[12:]
    kp, kv = env.task.tick_gains
    hips = np.array([jt == "hip" for jt in ACTUATOR_JOINT_TYPES])
    assert kp[hips] == pytest.approx(kp_hip) and kv[hips] == pytest.approx(kv_hip)
    assert kp[~hips] == pytest.approx(kp_knee) and kv[~hips] == pytest.approx(kv_knee)
    assert env.task.metrics["step_kp_hip"] == pytest.approx(kp_hip)
    calls = []

    def fake_evaluate(task, spec, episodes, seed, task_kwargs, *args, **kwargs):
        calls.append((spec, dict(task_kwargs)))
        record = {"seed": seed, "success": True, "fallen": False, "cost_of_transport": 1.0, "max_abs_yaw": 0.0}
        summary = {k: {"mean": float(v), "episodes": 1} for k, v in record.items() if k != "seed"}
        return {"episodes": [record], "seeds": [seed], "replicates": 1, "perturbation": 0.0, "summary": summary,
                "ci95": {}}

    specs = [path, "constant:agents/tuned_gait_gains/gait.json", "nominal"]
    robustness.run_suite(fake_evaluate, specs, ["learned", "constant", "nominal"], list(robustness.CONDITIONS), 1, 100)
    for spec, kwargs in calls:
        assert kwargs.get("gains_in_action", False) is (spec != "nominal")
        # The learned policy brings the ramp it was trained with; a constant acts the same with or without one.
        assert kwargs.get("action_blend", 0.0) == (0.1 if spec == path else 0.0)


def test_the_suite_takes_gains_policies_whose_action_the_default_task_does_not(tmp_path):
    path = _gains_policy_file(tmp_path)
    specs = f"nominal,{path},constant:agents/tuned_gait_gains/gait.json"
    fv = flags.FlagValues()
    evaluate.define_flags(fv)
    fv(["evaluate", "--suite", "robustness", "--policy", specs])
    assert evaluate.check_flags(fv)[0] == specs.split(",")  # each checked against its own layout's bounds
    fv = flags.FlagValues()
    evaluate.define_flags(fv)
    fv(["evaluate", "--policy", "constant:agents/tuned_gait_gains/gait.json"])  # trot_energy: 12 numbers
    with pytest.raises(cli.FlagError, match=r"--policy entry 'constant:.*shape \(16,\); expected \(12,\)"):
        evaluate.check_flags(fv)
