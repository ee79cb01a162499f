"""The evaluation tool: per-episode records, constant:PATH policies, strict JSON with intervals, undefined CoT,
labels, parallel episodes, and flags refused before any episode runs."""

import json
import math
import os

import numpy as np
import pytest
from absl import flags

from laelaps_dmc import cli, evaluate, statistics
from laelaps_dmc.env import metrics
from laelaps_dmc.learning import policy as policy_lib
from laelaps_dmc.control.controller import NOMINAL_LEG_ACTION

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: 2 agent steps per episode.
SHORT = {"time_limit": 1.0}


def _flags(*args):
    fv = flags.FlagValues()
    evaluate.define_flags(fv)
    fv(["evaluate", *args])
    return fv


def _strict(text):
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))


def _constant_file(tmp_path, action, name="gait.json"):
    path = tmp_path / name
    path.write_text(json.dumps({"action": [float(v) for v in action]}))
    return path


# ------------------------------------------------------------------------------------------------- episodes


def test_episode_records_agree_with_the_cost_of_transport_definition():
    result = evaluate.evaluate("trot_energy", "nominal", episodes=2, seed=0, task_kwargs={"time_limit": 2.0})
    assert [e["seed"] for e in result["episodes"]] == result["seeds"] == [0, 1]
    for ep in result["episodes"]:
        assert ep["steps"] == 4 and not ep["fallen"]
        assert ep["cost_of_transport"] == pytest.approx(ep["energy_total"] / (40.0 * 9.81 * ep["distance"]), rel=1e-6)
        assert ep["energy_total"] == pytest.approx(ep["energy_mechanical"] + ep["energy_electrical"])
        assert ep["trace"]["trunk_xy"][-1][0] == pytest.approx(ep["distance"], abs=1e-6)
        assert set(metrics.EPISODE_KEYS) <= set(ep)
    s = result["summary"]["distance"]
    assert s["mean"] == pytest.approx(np.mean([e["distance"] for e in result["episodes"]])) and s["episodes"] == 2


def test_constant_policy_file_runs_exactly_like_the_same_action(tmp_path):
    from laelaps_dmc import suite
    env = suite.load("laelaps", "trot_energy")
    path = _constant_file(tmp_path, env.task.nominal_action)
    const = evaluate.evaluate("trot_energy", f"constant:{path}", episodes=1, task_kwargs=SHORT)
    nominal = evaluate.evaluate("trot_energy", "nominal", episodes=1, task_kwargs=SHORT)
    assert const["episodes"] == nominal["episodes"]
    other = _constant_file(tmp_path, np.tile([0.0, -0.50, 0.03], 4), "other.json")
    ep = evaluate.evaluate("trot_energy", f"constant:{other}", episodes=1, task_kwargs=SHORT)["episodes"][0]
    assert ep["trace"]["actions"] == [[0.0, -0.50, 0.03] * 4] * 2


def test_a_one_set_gains_constant_runs_on_a_phase_gains_task_as_on_the_one_set_task():
    """A 16-number gait-plus-gains file is the 20-number action with the same gains in stance and in swing."""
    gains_file = "constant:" + os.path.join(ROOT, "agents", "tuned_gait_gains", "gait.json")
    kwargs = {"time_limit": 2.0, "action_blend": 0.1}
    one_set = evaluate.evaluate("trot_cot_gains", gains_file, episodes=1, task_kwargs=kwargs)["episodes"][0]
    phase = evaluate.evaluate("trot_cot_gains", gains_file, episodes=1,
                              task_kwargs={**kwargs, "phase_gains": True})["episodes"][0]
    assert phase["cost_of_transport"] == one_set["cost_of_transport"]
    assert phase["trace"]["trunk_xy"] == one_set["trace"]["trunk_xy"]
    assert len(phase["trace"]["actions"][0]) == 20 and phase["trace"]["actions"][0][16:] == \
        phase["trace"]["actions"][0][12:16]


@pytest.mark.parametrize("content, match", [
    ("not json", "not valid JSON"),
    ('{"actions": []}', 'no "action"'),
    ('{"action": [0.0, -0.5, 0.05]}', r"shape \(3,\)"),
    ('{"action": [NaN, -0.5, 0.05, 0, -0.5, 0.05, 0, -0.5, 0.05, 0, -0.5, 0.05]}',
     "non-finite entries at indices \\[0\\]"),
    ('{"action": [0.0, -0.5, 0.5, 0, -0.5, 0.05, 0, -0.5, 0.05, 0, -0.5, 0.05]}', r"\[2\]=0.5 not in \[0, 0.1\]"),
])
def test_bad_constant_files_are_refused_with_the_reason(tmp_path, content, match):
    path = tmp_path / "bad.json"
    path.write_text(content)
    from laelaps_dmc.control.controller import ACTION_LOWER, ACTION_UPPER
    with pytest.raises(ValueError, match=match):
        policy_lib.check_policy_spec(f"constant:{path}", ACTION_LOWER, ACTION_UPPER)
    with pytest.raises(FileNotFoundError, match="missing.json"):
        policy_lib.check_policy_spec(f"constant:{tmp_path / 'missing.json'}")


def test_parallel_episodes_equal_serial_ones():
    serial = evaluate.evaluate("trot_energy", "random", episodes=2, task_kwargs=SHORT)
    parallel = evaluate.evaluate("trot_energy", "random", episodes=2, task_kwargs=SHORT, num_workers=2)
    assert parallel["episodes"] == serial["episodes"]


# ------------------------------------------------------------------------------------------- summary and JSON


def _fake_episode(distance, cot, success=False):
    ep = {k: 0.0 for k in metrics.EPISODE_KEYS}
    ep.update(distance=distance, cost_of_transport=cot, success=success, fallen=False, steps=4,
              trace={"time": [0.0, 0.5], "trunk_xy": [[0, 0], [distance, 0]], "yaw": [0, 0],
                     "actions": [[0.0] * 12], "energy_mechanical": [1.0], "energy_electrical": [1.0]})
    return ep


def test_undefined_cot_is_null_skipped_by_the_mean_and_counted():
    episodes = [_fake_episode(0.5, 2.0, True), _fake_episode(-0.1, None), _fake_episode(0.4, 3.0)]
    summary, ci = evaluate.summarise(episodes)
    assert summary["cost_of_transport"] == {"mean": 2.5, "episodes": 2}
    assert summary["distance"]["episodes"] == 3 and summary["success"]["mean"] == pytest.approx(1 / 3)
    assert 2.0 <= ci["cost_of_transport"]["low"] <= ci["cost_of_transport"]["high"] <= 3.0
    entry = {"label": "x", "policy": "x", "task": "trot", "seeds": [0, 1, 2], "episodes": episodes,
             "summary": summary, "ci95": ci, "conventions": evaluate.CONVENTIONS}
    report = _strict(evaluate.report_json([entry]))
    assert report[0]["episodes"][1]["cost_of_transport"] is None
    assert "null" in report[0]["conventions"]["cost_of_transport"]
    none = evaluate.summarise([_fake_episode(-0.1, None)])
    assert none[0]["cost_of_transport"] == {"mean": None, "episodes": 0}
    assert "| x | 3 | 2.50 [" in evaluate.markdown_table([entry])
    with pytest.raises(ValueError):  # a NaN never reaches a report
        evaluate.report_json([{"cost_of_transport": math.nan}])
    # The task side: a CoT metric of -1 (distance <= 0) becomes None in the record.
    record = metrics.episode_record({**{m.name: 0.0 for m in metrics.EPISODE_METRICS},
                                     "cost_of_transport": metrics.COT_UNDEFINED}, 0.0, 1)
    assert record["cost_of_transport"] is None


def test_bootstrap_interval_is_seeded_deterministic_and_covers_the_mean():
    x = [1.02, 1.10, 2.39, 1.21, 0.95]
    a = statistics.mean_interval(x, seed=0)
    assert a == statistics.mean_interval(x, seed=0)
    assert a != statistics.mean_interval(x, seed=1)
    assert min(x) <= a["low"] < a["mean"] < a["high"] <= max(x) and a["n"] == 5
    assert statistics.mean_interval([None, 2.0, None]) == {**statistics.mean_interval([2.0]), "n": 1}
    assert statistics.mean_interval([2.0])["low"] == 2.0 == statistics.mean_interval([2.0])["high"]
    with pytest.raises(ValueError, match="NaN"):
        statistics.mean_interval([1.0, math.nan])


def test_relative_change_interval_is_the_papers_kind_of_change():
    # The paper's section-4 numbers as two groups of one run each: 1.89 / 3.01 - 1 = -37 %.
    one = statistics.relative_change_interval([3.01], [1.89])
    assert one["mean"] == pytest.approx(-0.372, abs=1e-3) and one["low"] == one["high"] == one["mean"]
    ref, treated = [3.0, 3.4, 2.6], [1.9, 2.1, 1.7]
    c = statistics.relative_change_interval(ref, treated, seed=0)
    assert c == statistics.relative_change_interval(ref, treated, seed=0)
    assert c["low"] < c["mean"] < c["high"] < 0.0 and (c["n_reference"], c["n_treated"]) == (3, 3)
    # Worst and best resamples bound it: the lowest treated over the highest reference, and the other way round.
    assert min(treated) / max(ref) - 1 <= c["low"] and c["high"] <= max(treated) / min(ref) - 1
    assert statistics.relative_change_interval([], [1.0])["mean"] is None
    assert statistics.relative_change_interval([None, 2.0], [3.0])["mean"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="NaN"):
        statistics.relative_change_interval([1.0, math.nan], [1.0])


def test_cli_writes_strict_json_with_intervals_and_unique_labels(tmp_path, capsys):
    a, b = tmp_path / "run_a", tmp_path / "run_b"
    a.mkdir(), b.mkdir()
    pa, pb = _constant_file(a, np.tile(NOMINAL_LEG_ACTION, 4)), _constant_file(b, [-0.06, -0.52, 0.08] * 4)
    out = tmp_path / "report"
    assert evaluate.run(_flags("--policy", f"nominal,constant:{pa},constant:{pb}", "--episodes", "2",
                               "--replicates", "1", "--task_kwargs", json.dumps(SHORT), "--output_dir", str(out))) == 0
    report = _strict((out / "report.json").read_text())
    assert [r["label"] for r in report] == ["nominal", "constant:run_a/gait", "constant:run_b/gait"]
    for entry in report:
        assert entry["seeds"] == [100, 101] and len(entry["episodes"]) == 2
        for key in metrics.EPISODE_KEYS:
            s, ci = entry["summary"][key], entry["ci95"][key]
            assert s["episodes"] == 2
            assert ci["low"] <= s["mean"] <= ci["high"]
        assert all("max_abs_yaw" in e and "success" in e for e in entry["episodes"])
    assert report[0]["episodes"] == report[1]["episodes"]  # the same action as the nominal
    md = (out / "report.md").read_text()
    assert "constant:run_b/gait" in md and "95 %" in md
    assert "`python -m laelaps_dmc.evaluate --episodes=2 --output_dir=" in md  # the command that reproduces it
    assert "--replicates=1" in md
    assert (out / "evaluation.png").stat().st_size > 10_000


def test_labels_tell_runs_apart():
    assert evaluate.policy_labels(["runs/a/policy.pt", "runs/b/policy.pt"]) == ["a", "b"]
    assert evaluate.policy_labels(["x/run/policy.pt", "y/run/policy.pt"]) == ["x/run", "y/run"]
    assert evaluate.policy_labels(["nominal", "nominal"]) == ["nominal", "nominal#2"]
    assert evaluate.policy_labels(["agents/trot_energy_sac/policy.pt", "constant:agents/tuned_gait/gait.json"]) == \
        ["trot_energy_sac", "constant:tuned_gait/gait"]


# -------------------------------------------------------------------------------------- replicates, the protocol


def test_replicates_keep_the_seed_and_differ_only_by_a_reproducible_perturbation():
    kwargs = {"time_limit": 3.0}
    exact = evaluate.run_episode("trot_energy", "nominal", 100, kwargs)
    r0 = evaluate.run_episode("trot_energy", "nominal", 100, kwargs, replicate=0, perturbation=1e-6)
    r0_again = evaluate.run_episode("trot_energy", "nominal", 100, kwargs, replicate=0, perturbation=1e-6)
    r1 = evaluate.run_episode("trot_energy", "nominal", 100, kwargs, replicate=1, perturbation=1e-6)
    assert r0 == r0_again  # seeded: the same replicate is the same episode
    assert (r0["replicate"], r1["replicate"]) == (0, 1)
    assert len({exact["energy_total"], r0["energy_total"], r1["energy_total"]}) == 3  # three different branches
    # 1e-6 m / rad is a perturbation, not a new start: the initial yaw is the seed's, to 1e-5 rad
    yaws = [e["trace"]["yaw"][0] for e in (exact, r0, r1)]
    assert max(yaws) - min(yaws) < 1e-5 and abs(yaws[0]) > 1e-4


def test_published_protocol_runs_every_seed_replicates_times_and_clusters_by_seed():
    result = evaluate.evaluate("trot_energy", "nominal", episodes=2, seed=100, task_kwargs=SHORT, replicates=3,
                               perturbation=1e-6)
    assert [(e["seed"], e["replicate"]) for e in result["episodes"]] == [(s, r) for s in (100, 101) for r in range(3)]
    values = [e["energy_total"] for e in result["episodes"]]
    clustered = statistics.clustered_mean_interval([values[:3], values[3:]])
    assert result["summary"]["energy_total"] == {"mean": pytest.approx(np.mean(values)), "episodes": 6}
    assert result["ci95"]["energy_total"] == {"low": clustered["low"], "high": clustered["high"]}
    assert "cluster-bootstrap" in evaluate.protocol_text(result)
    with pytest.raises(ValueError, match="replicates=2 needs perturbation > 0"):
        evaluate.evaluate("trot_energy", "nominal", episodes=1, task_kwargs=SHORT, replicates=2)
    flags_ = _flags()
    assert (flags_.episodes, flags_.replicates, flags_.perturbation) == (20, 3, 1e-6)  # the published protocol


def test_cluster_bootstrap_resamples_seeds_not_episodes():
    values = [0.9, 1.0, 1.1, 2.0]
    assert statistics.clustered_mean_interval([[v] for v in values]) == {
        **statistics.mean_interval(values), "groups": 4, "method": "cluster bootstrap over seeds"}
    # two seeds whose replicates agree closely: the interval spans the seeds' spread, not the replicates'
    tight = statistics.clustered_mean_interval([[1.0, 1.001, 0.999], [2.0, 2.001, 1.999]])
    assert tight["low"] < 1.05 and tight["high"] > 1.95 and tight["n"] == 6 and tight["groups"] == 2
    assert statistics.clustered_mean_interval([[None], [None, None]])["mean"] is None


def test_cli_draws_a_progress_bar_unless_told_not_to(capsys):
    evaluate.run(_flags("--policy", "nominal", "--episodes", "2", "--replicates", "1", "--task_kwargs",
                        json.dumps(SHORT)))
    assert "2/2" in capsys.readouterr().err
    evaluate.run(_flags("--policy", "nominal", "--episodes", "2", "--replicates", "1", "--noprogress",
                        "--task_kwargs", json.dumps(SHORT)))
    assert "episode" not in capsys.readouterr().err


def test_the_ellipse_centre_ticks_do_not_overlap(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result = evaluate.evaluate("trot_energy", "agents/trot_energy/policy.pt", episodes=1, task_kwargs={"time_limit": 4.0})
    captured = {}
    real_close = plt.close
    plt.close = lambda fig: captured.setdefault("fig", fig)
    try:
        evaluate.plot([result], str(tmp_path / "e.png"))
    finally:
        plt.close = real_close
    fig = captured["fig"]
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        boxes = [t.get_window_extent(renderer) for t in ax.get_xticklabels() if t.get_text() and t.get_visible()]
        boxes = [b for b in boxes if ax.bbox.x0 - 5 <= (b.x0 + b.x1) / 2 <= ax.bbox.x1 + 5]  # drawn ticks only
        for left, right in zip(boxes, boxes[1:]):
            assert left.x1 <= right.x0, f"x tick labels overlap in {ax.get_title()!r}"
    real_close(fig)


# ----------------------------------------------------------------------------------------------- refused input


@pytest.mark.parametrize("args, match", [
    (["--episodes", "0"], "--episodes=0"),
    (["--num_workers", "0"], "--num_workers=0"),
    (["--bootstrap_resamples", "0"], "--bootstrap_resamples=0"),
    (["--task", "gallop"], "--task='gallop'"),
    (["--policy", "nominal,,random"], "--policy="),
    (["--task_kwargs", "[1]"], "--task_kwargs"),
    (["--replicates", "0"], "--replicates=0"),
    (["--replicates", "2", "--perturbation", "0"], "--perturbation=0"),
    (["--perturbation", "0.5"], "--perturbation=0.5"),
])
def test_impossible_flags_are_refused_naming_the_flag(args, match):
    with pytest.raises(cli.FlagError, match=match):
        evaluate.run(_flags(*args))


def test_every_policy_is_checked_before_the_first_episode(tmp_path, monkeypatch):
    ran = []
    monkeypatch.setattr(evaluate, "run_episode", lambda *a: ran.append(a))
    with pytest.raises(cli.FlagError, match="missing.pt"):
        evaluate.run(_flags("--policy", f"nominal,{tmp_path / 'missing.pt'}", "--episodes", "1"))
    bad = tmp_path / "far.json"
    bad.write_text(json.dumps({"action": [0.2, -0.5, 0.05] * 4}))
    with pytest.raises(cli.FlagError, match="outside the task's action bounds"):
        evaluate.run(_flags("--policy", f"nominal,constant:{bad}", "--episodes", "1"))
    assert ran == []
