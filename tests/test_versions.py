"""The mujoco / dm-control version warning of `load_policy` (and, in test_train.py, of `train --resume`).

Doctored "versions" entries (mujoco "0.0.0") stand in for a file made with another MuJoCo. ~10 s (one subprocess).
"""

import json
import os
import subprocess
import sys
import warnings
from importlib import metadata

import pytest
import torch

from laelaps_dmc import load_policy, versions
from laelaps_dmc.learning.policy import build_mlp, policy_data

OLD = "0.0.0"


def _caught(fn, *args):
    """(fn's result, the VersionMismatchWarnings it raised), each warning counted (no once-per-location filter)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = fn(*args)
    return result, [w for w in caught if issubclass(w.category, versions.VersionMismatchWarning)]


def _policy_file(path, **changes):
    """A small policy.pt as `policy_data` writes it, with top-level entries replaced (None: removed)."""
    torch.manual_seed(0)
    layers = [{"weight": torch.randn(8, 90), "bias": torch.zeros(8)},
              {"weight": torch.randn(24, 8), "bias": torch.zeros(24)}]
    data = policy_data(task_name="trot", obs_dim=90, action_dim=12, observation_keys=[], action_low=[-0.1] * 12,
                       action_high=[0.1] * 12, actor_mlp=build_mlp(layers, "relu"), hidden_sizes=[8],
                       activation="relu", config={}, step=3)
    for key, value in changes.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    torch.save(data, path)
    return str(path)


def _installed(**changes):
    return {**versions.physics_versions(), **changes}


def test_physics_versions_are_the_installed_distributions():
    assert versions.physics_versions() == {"mujoco": metadata.version("mujoco"),
                                           "dm-control": metadata.version("dm-control")}


def test_a_different_version_warns_once_in_one_line_and_matching_ones_not_at_all():
    message, caught = _caught(versions.version_mismatch_warning, _installed(mujoco=OLD), "runs/a/policy.pt")
    assert len(caught) == 1 and str(caught[0].message) == message and "\n" not in message
    installed = versions.physics_versions()
    assert message.startswith(f"runs/a/policy.pt was made with mujoco {OLD} / dm-control {installed['dm-control']};")
    assert f"installed: mujoco {installed['mujoco']} / dm-control {installed['dm-control']}" in message
    assert message.endswith("its numbers may not reproduce")
    _, caught = _caught(versions.version_mismatch_warning, _installed(), "runs/a/policy.pt")
    assert caught == []
    # Only the physics decides: another torch is no reason to warn; nothing recorded, no warning.
    _, caught = _caught(versions.version_mismatch_warning, _installed(torch="0.0.1"), "x")
    assert caught == []
    for nothing in (None, {}, {"torch": "2.0"}, "4.0.1"):
        assert versions.version_mismatch(nothing, "x") is None
    # A partial entry is compared on what it records.
    assert versions.version_mismatch({"dm-control": OLD}, "x") is not None
    assert versions.version_mismatch({"mujoco": versions.physics_versions()["mujoco"]}, "x") is None


def test_a_written_policy_file_records_the_installed_versions(tmp_path):
    path = _policy_file(tmp_path / "policy.pt")
    assert torch.load(path, weights_only=True)["versions"] == versions.physics_versions()
    policy, caught = _caught(load_policy, path)
    assert caught == [] and policy.versions == versions.physics_versions()


def test_load_policy_warns_once_for_a_file_made_with_another_mujoco(tmp_path):
    path = _policy_file(tmp_path / "policy.pt", versions=_installed(mujoco=OLD))
    policy, caught = _caught(load_policy, path)
    assert len(caught) == 1 and f"{path} was made with mujoco {OLD}" in str(caught[0].message)
    assert policy.versions["mujoco"] == OLD
    assert policy(torch.zeros(90).numpy()).shape == (12,)  # a warning, not a refusal


def test_an_old_file_falls_back_to_its_config_then_to_the_config_json_beside_it(tmp_path):
    # Its own config's "versions" (every policy.pt that train wrote before the top-level entry).
    (tmp_path / "a").mkdir()
    path = _policy_file(tmp_path / "a" / "policy.pt", versions=None, config={"versions": _installed(mujoco=OLD)})
    _, caught = _caught(load_policy, path)
    assert len(caught) == 1 and f"mujoco {OLD}" in str(caught[0].message)
    # Neither: the run's config.json next to the file.
    (tmp_path / "b").mkdir()
    path = _policy_file(tmp_path / "b" / "policy.pt", versions=None)
    _, caught = _caught(load_policy, path)
    assert caught == []  # nothing recorded anywhere: no warning
    with open(tmp_path / "b" / "config.json", "w") as f:
        json.dump({"task": "trot", "versions": _installed(mujoco=OLD, torch="2.13.0")}, f)
    _, caught = _caught(load_policy, path)
    assert len(caught) == 1 and f"mujoco {OLD}" in str(caught[0].message)
    with open(tmp_path / "b" / "config.json", "w") as f:
        json.dump({"task": "trot", "versions": _installed()}, f)
    _, caught = _caught(load_policy, path)
    assert caught == []
    # The file's own entry wins over a config.json of another run beside it.
    path = _policy_file(tmp_path / "b" / "other.pt")
    _, caught = _caught(load_policy, path)
    assert caught == []
    with open(tmp_path / "b" / "config.json", "w") as f:
        f.write("{not json")
    _, caught = _caught(load_policy, _policy_file(tmp_path / "b" / "policy.pt", versions=None))
    assert caught == []  # an unreadable config.json is no provenance


def test_a_tool_prints_the_warning_as_one_line(tmp_path):
    """`python -m laelaps_dmc.export` loads the policy: one `...: warning: ...` line, even though the tool loads it
    once and the warning filter is Python's default."""
    path = _policy_file(tmp_path / "policy.pt", versions=_installed(mujoco=OLD))
    out = tmp_path / "out" / "policy.onnx"
    env = dict(os.environ, MUJOCO_GL="egl")
    env.pop("PYTHONWARNINGS", None)
    pytest.importorskip("onnx")
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.export", path, "--output", str(out),
                           "--check_samples", "0"], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if OLD in line]
    assert lines == [f"python -m laelaps_dmc.export: warning: {path} was made with mujoco {OLD} / dm-control "
                     f"{versions.physics_versions()['dm-control']}; installed: mujoco "
                     f"{versions.physics_versions()['mujoco']} / dm-control "
                     f"{versions.physics_versions()['dm-control']}: its numbers may not reproduce"], proc.stderr
    assert "warnings.warn" not in proc.stderr and out.is_file()


def test_evaluate_reports_a_policy_made_with_another_mujoco_once(tmp_path):
    from laelaps_dmc import evaluate

    other = _policy_file(tmp_path / "other.pt", versions=_installed(mujoco="0.0.0"))
    same = _policy_file(tmp_path / "same.pt")
    result, caught = _caught(evaluate.evaluate, "trot", other, 2, 100, {"time_limit": 1.0}, 2)  # 2 worker processes
    assert "mujoco 0.0.0" in result["version_mismatch"] and len(caught) >= 1
    assert result["versions"] == versions.physics_versions()
    assert evaluate.evaluate("trot", same, 1, task_kwargs={"time_limit": 1.0})["version_mismatch"] is None
    assert evaluate.evaluate("trot", "nominal", 1, task_kwargs={"time_limit": 1.0})["version_mismatch"] is None


def test_a_policy_re_evaluated_on_the_installed_stack_does_not_warn(tmp_path):
    """A policy trained on another MuJoCo whose evaluation beside it was made on the installed one: its numbers are
    this stack's, so no warning; an evaluation from another stack does not silence it."""
    folder = tmp_path / "agent"
    folder.mkdir()
    path = _policy_file(folder / "policy.pt", versions=_installed(mujoco="0.0.0"))
    evaluation = folder / "evaluation.json"
    evaluation.write_text(json.dumps([{"policy": "agents/agent/policy.pt", "versions": _installed()}]))
    _, caught = _caught(load_policy, path)
    assert caught == []
    evaluation.write_text(json.dumps([{"policy": "agents/agent/policy.pt", "versions": _installed(mujoco="0.0.1")}]))
    _, caught = _caught(load_policy, path)
    assert len(caught) == 1 and "mujoco 0.0.0" in str(caught[0].message)
    evaluation.write_text(json.dumps([{"policy": "agents/other/best_policy.pt", "versions": _installed()}]))
    _, caught = _caught(load_policy, path)  # an evaluation of another file says nothing about this one
    assert len(caught) == 1
