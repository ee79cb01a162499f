"""`python -m laelaps_dmc.export`: the ONNX file computes load_policy's action.

Needs the `onnx` extra (onnx, onnxruntime); skipped without it. ~5 s.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from laelaps_dmc import cli, export, load_policy, suite  # noqa: E402
from laelaps_dmc.env.observations import flatten_observation  # noqa: E402
from laelaps_dmc.learning.policy import build_mlp, policy_data  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = os.path.join(ROOT, "agents", "trot_energy", "policy.pt")


def _session(path):
    return ort.InferenceSession(path, providers=["CPUExecutionProvider"])


def _onnx_actions(path, observations):
    return _session(path).run(["action"], {"observation": np.asarray(observations, np.float32)})[0]


def _reference(policy, observations):
    return np.stack([policy(row) for row in observations])


def _synthetic_policy(path, *, obs_dim, activation, hidden, seed, weight_scale=1.0, prior=None,
                      prior_map="piecewise"):
    """A policy file with random weights, asymmetric bounds and the given activation (no training needed); `prior`
    a share of each entry's range from its lower bound, mapped by `prior_map`."""
    torch.manual_seed(seed)
    sizes = [obs_dim, *hidden, 24]
    layers = [{"weight": torch.randn(o, i) * weight_scale / np.sqrt(i), "bias": torch.randn(o) * 0.5}
              for i, o in zip(sizes[:-1], sizes[1:])]
    low = -0.3 + 0.05 * np.arange(12) / 12
    high = low + 0.1 + 0.1 * np.linspace(0, 1, 12)
    data = policy_data(task_name="trot", obs_dim=obs_dim, action_dim=12, observation_keys=["a"] * 3,
                       action_low=low, action_high=high, actor_mlp=build_mlp(layers, activation),
                       hidden_sizes=hidden, activation=activation, config={}, step=7,
                       prior=None if prior is None else low + np.asarray(prior) * (high - low), prior_map=prior_map)
    torch.save(data, path)
    return path


@pytest.fixture(scope="module")
def shipped_onnx(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("onnx") / "policy.onnx")
    policy = export.export(SHIPPED, out)
    return out, policy


def test_shipped_policy_matches_load_policy_on_random_observations(shipped_onnx):
    path, policy = shipped_onnx
    obs = export.random_observations(2000, 90, seed=3)
    actions = _onnx_actions(path, obs)
    assert actions.shape == (2000, 12) and actions.dtype == np.float32
    np.testing.assert_allclose(actions, _reference(policy, obs), rtol=0, atol=1e-5)
    assert np.all(actions >= policy.action_low - 1e-7) and np.all(actions <= policy.action_high + 1e-7)
    # The comparison is not vacuous: the actions vary across observations and are not all at the bounds.
    assert np.ptp(actions, axis=0).min() > 1e-3


def test_shipped_policy_matches_on_the_robots_own_observations(shipped_onnx):
    path, policy = shipped_onnx
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0})
    timestep, rows = env.reset(), []
    for _ in range(4):
        rows.append(flatten_observation(timestep.observation))
        timestep = env.step(policy(timestep.observation))
    rows = np.stack(rows)
    np.testing.assert_allclose(_onnx_actions(path, rows), _reference(policy, rows), rtol=0, atol=1e-5)
    # batch 1 (one control step on the robot) gives the same numbers as a row of a batch
    np.testing.assert_array_equal(_onnx_actions(path, rows[:1]), _onnx_actions(path, rows)[:1])


def test_file_names_shapes_and_metadata(shipped_onnx):
    path, policy = shipped_onnx
    session = _session(path)
    (inp,), (out,) = session.get_inputs(), session.get_outputs()
    assert (inp.name, inp.shape, inp.type) == ("observation", ["batch", 90], "tensor(float)")
    assert (out.name, out.shape, out.type) == ("action", ["batch", 12], "tensor(float)")
    meta = session.get_modelmeta().custom_metadata_map
    assert meta["task_name"] == "trot_energy" and meta["step"] == str(policy.step)
    assert json.loads(meta["observation_keys"]) == list(policy.observation_keys)
    np.testing.assert_allclose(json.loads(meta["action_low"]), policy.action_low)
    model = onnx.load(path)
    assert model.opset_import[0].version == export.OPSET and model.ir_version == export.IR_VERSION


@pytest.mark.parametrize("activation,obs_dim,hidden", [("tanh", 91, [32]), ("elu", 90, [64, 32, 16])])
def test_other_activations_and_step_progress(tmp_path, activation, obs_dim, hidden):
    pt = _synthetic_policy(str(tmp_path / "p.pt"), obs_dim=obs_dim, activation=activation, hidden=hidden, seed=1,
                           weight_scale=3.0)
    policy = export.export(pt, str(tmp_path / "p.onnx"))
    obs = export.random_observations(500, obs_dim, seed=4)
    actions = _onnx_actions(str(tmp_path / "p.onnx"), obs)
    reference = _reference(policy, obs)
    np.testing.assert_allclose(actions, reference, rtol=0, atol=1e-5)
    assert np.isclose(reference, policy.action_high).any()  # large weights: the saturated tanh and clip are checked


@pytest.mark.parametrize("prior_map", ["piecewise", "symmetric"])
def test_a_prior_in_a_corner_is_mapped_in_the_onnx_file_as_in_load_policy(tmp_path, prior_map):
    """Priors 1e-3 of the range from a bound (a tuned gait's corner): the file maps and clips as the policy does."""
    prior = np.tile([1e-3, 0.5, 1 - 1e-3], 4)
    pt = _synthetic_policy(str(tmp_path / "p.pt"), obs_dim=90, activation="relu", hidden=[16], seed=3,
                           weight_scale=2.0, prior=prior, prior_map=prior_map)
    policy = export.export(pt, str(tmp_path / "p.onnx"))
    assert policy.action_prior_map == prior_map
    obs = export.random_observations(500, 90, seed=5)
    reference = _reference(policy, obs)
    np.testing.assert_allclose(_onnx_actions(str(tmp_path / "p.onnx"), obs), reference, rtol=0, atol=1e-5)
    at_low = np.isclose(reference[:, 0], policy.action_low[0], rtol=0, atol=1e-12)
    # Piecewise, the bound next to the prior is met only at tanh = -1; symmetric, past 1e-3 of the far side's range.
    assert bool(at_low.mean() > 0.2) is (prior_map == "symmetric")


def test_check_detects_a_file_that_does_not_match(tmp_path, shipped_onnx):
    path, policy = shipped_onnx
    assert export.check(path, policy, samples=200, tolerance=1e-5) <= 1e-5
    other = load_policy(_synthetic_policy(str(tmp_path / "other.pt"), obs_dim=90, activation="relu", hidden=[8],
                                          seed=2))
    with pytest.raises(ValueError, match="differs from load_policy"):
        export.check(path, other, samples=200, tolerance=1e-5)


def test_command_line(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl")
    out = tmp_path / "robot.onnx"
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.export", SHIPPED, "--output", str(out),
                           "--check_samples", "300"], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert out.is_file() and "checked: onnxruntime matches load_policy within" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.export", str(tmp_path / "missing.pt")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2 and "missing.pt does not exist" in proc.stderr and "Traceback" not in proc.stderr


def test_without_output_it_writes_into_the_current_directory(tmp_path):
    """Not beside the policy (agents/ is inside the repository): `./<stem>.onnx`, and the name is printed."""
    beside = os.path.splitext(SHIPPED)[0] + ".onnx"
    assert not os.path.exists(beside)
    env = dict(os.environ, MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.export", SHIPPED, "--check_samples", "0"],
                          capture_output=True, text=True, env=env, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "policy.onnx").is_file() and not os.path.exists(beside)
    assert proc.stdout.startswith(f"wrote {os.path.join(os.curdir, 'policy.onnx')}: trot_energy policy")
    assert export.default_output("runs/a/best_policy.pt") == os.path.join(os.curdir, "best_policy.onnx")


def test_missing_output_directories_are_created(tmp_path):
    out = tmp_path / "new" / "deeper" / "robot.onnx"
    export.export(SHIPPED, str(out))
    assert _onnx_actions(str(out), np.zeros((1, 90))).shape == (1, 12)
    # What cannot be made is a one-line flag error naming --output, not a traceback.
    (tmp_path / "a_file").write_text("")
    with pytest.raises(cli.FlagError, match=r"--output=.*a_file.*robot.onnx.*cannot create its directory"):
        export.export(SHIPPED, str(tmp_path / "a_file" / "robot.onnx"))
    with pytest.raises(cli.FlagError, match=r"--output=.*not allowed; expected a file name, not a directory"):
        export.export(SHIPPED, str(tmp_path / "new"))


def test_evaluate_runs_the_exported_file_as_the_robot_would(shipped_onnx, tmp_path):
    """An `.onnx` policy spec runs in onnxruntime: the same goals and nearly the same CoT as the policy.pt it came
    from (float32 inference moves the chaotic trajectories by a little)."""
    from laelaps_dmc import evaluate
    onnx_path = shipped_onnx[0]
    torch_run = evaluate.evaluate("trot_energy", SHIPPED, 2, 100)
    onnx_run = evaluate.evaluate("trot_energy", onnx_path, 2, 100)
    assert onnx_run["summary"]["success"]["mean"] == torch_run["summary"]["success"]["mean"] == 1.0
    assert onnx_run["summary"]["cost_of_transport"]["mean"] == pytest.approx(
        torch_run["summary"]["cost_of_transport"]["mean"], rel=0.03)
    from laelaps_dmc.learning import policy as policy_lib
    with pytest.raises(FileNotFoundError, match="does not exist"):
        policy_lib.check_policy_spec(str(tmp_path / "missing.onnx"))
    env = suite.load("laelaps", "trot_energy_gains", task_kwargs={"random": 0})
    with pytest.raises(ValueError, match=r"gains_in_action=True \(trained with False\)"):
        policy_lib.make_policy(onnx_path, env)


def test_a_terrain_agent_runs_the_robustness_suite_from_its_onnx_file(tmp_path):
    """Issue 26: the robust agent's export runs the benchmark. The terrain agent's critic read privileged state in
    training; its actor, and so the ONNX file, reads only the IMU, so the suite's plain tasks feed it unchanged and
    it trots as the policy.pt does: the same goal, and the same CoT within float32's reach. On level ground float32
    against float64 moves the CoT by 0.1 %; on bumps each contact amplifies the difference (1.4 % on seed 100's 2 cm
    ground, measured 2026-12-24), so rough ground is held to 3 %."""
    from laelaps_dmc import evaluate, robustness
    pt = os.path.join(ROOT, "benchmarks", "results", "terrain_agent", "seed0_60000steps", "best_policy.pt")
    onnx_path = str(tmp_path / "terrain.onnx")
    export.export(pt, onnx_path)
    rows = robustness.run_suite(evaluate.evaluate, [pt, onnx_path], ["pt", "onnx"], ["flat", "rough_2cm"],
                                episodes=1, seed=100, resamples=200)
    by_label = {r["label"]: r for r in rows}
    for name, rel in (("flat", 0.01), ("rough_2cm", 0.03)):
        pt_summary = by_label["pt"]["conditions"][name]["summary"]
        onnx_summary = by_label["onnx"]["conditions"][name]["summary"]
        assert onnx_summary["success"]["mean"] == pt_summary["success"]["mean"] == 1.0
        assert onnx_summary["cost_of_transport"]["mean"] == pytest.approx(pt_summary["cost_of_transport"]["mean"],
                                                                          rel=rel)
