"""benchmarks/terrain_report.py: which runs count, which seed is the median, and the issue's verdict on it."""

import json
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import terrain_report  # noqa: E402
from laelaps_dmc import robustness  # noqa: E402


def condition(success, cot, fallen=0.0):
    return {"summary": {"success": {"mean": success}, "fallen": {"mean": fallen},
                        "cost_of_transport": {"mean": cot}}}


def result(label, goals, flat_cot=1.0, cot=1.5):
    """A benchmark entry with `goals` {condition: goal rate} (1.0 elsewhere), as robustness.run_suite shapes it."""
    conditions = {n: condition(goals.get(n, 1.0), flat_cot if n == "flat" else cot) for n in robustness.CONDITIONS}
    return {"label": label, "policy": label, "conditions": conditions,
            "summary": robustness.policy_summary(conditions)}


def fake_run(root, seed, steps, total_steps, res=None):
    d = root / f"terrain_seed{seed}"
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"total_steps": total_steps}))
    (d / "metrics.csv").write_text("kind,step\n" + "".join(f"update,{s}\n" for s in range(0, steps + 1, 100)))
    (d / "best_policy.pt").write_bytes(b"not read: the benchmark below is cached")
    return d


def test_the_median_is_ranked_by_the_worst_condition_then_the_mean_goal_rate_then_the_cot(tmp_path):
    rows = [{"seed": 0, "result": result("a", {"rough_6cm": 0.4})},
            {"seed": 1, "result": result("b", {"rough_6cm": 0.9})},
            {"seed": 2, "result": result("c", {"rough_6cm": 0.9, "slope_-8deg": 0.9})},
            {"seed": 3, "result": result("d", {"rough_6cm": 0.9}, cot=1.2)}]
    assert [r["seed"] for r in sorted(rows, key=terrain_report.rank_key)] == [3, 1, 2, 0]
    assert terrain_report.median_row(rows)["seed"] == 1  # of four, the better of the middle two
    assert terrain_report.median_row(rows[:3])["seed"] == 2
    assert terrain_report.hardest(rows[2]["result"], 2) == ["slope_-8deg", "rough_6cm"]


@pytest.mark.parametrize("goals, flat_cot, met", [({}, 1.03, True), ({"push_10Ns": 0.9}, 1.03, False),
                                                  ({}, 1.04, False), ({"rough_6cm": 0.95}, 0.80, True)])
def test_the_verdict_is_95_percent_everywhere_and_a_flat_cot_within_15_percent(goals, flat_cot, met):
    v = terrain_report.verdict(result("x", goals, flat_cot=flat_cot), tuned_flat=0.90)
    assert v["met"] is met
    assert v["flat_cot_limit"] == pytest.approx(1.035)
    assert v["conditions_below"] == sorted(n for n, g in goals.items() if g < 0.95)
    assert terrain_report.verdict(result("x", {}), tuned_flat=None)["met"] is False  # no reference: not met


def test_unfinished_runs_are_left_out_and_shipping_needs_enough_seeds(tmp_path, capsys):
    runs, results_dir = tmp_path / "runs", tmp_path / "results"
    fake_run(runs, 0, 600, 600)
    fake_run(runs, 1, 300, 600)
    (runs / "not_a_run").mkdir()
    found = terrain_report.find_runs(str(runs))
    assert [(r["seed"], r["finished"]) for r in found] == [(0, True), (1, False)]
    cached = results_dir / "seed0_600steps"
    cached.mkdir(parents=True)
    (cached / "robustness.json").write_text(json.dumps([result("seed 0", {"rough_6cm": 0.4})]))
    args = ["--runs", str(runs), "--results_dir", str(results_dir), "--agents_dir", str(tmp_path / "agents")]
    assert terrain_report.report(terrain_report.parse(args + ["--ship"])) == 1
    out = capsys.readouterr().out
    assert "seed 1: 300 of 600 steps, not finished" in out and "needs 3 finished seeds, 1 are" in out
    assert "every condition >= 95 %: no, rough_6cm" in out
    assert not (tmp_path / "agents").exists()
    assert (results_dir / "report.md").exists() and (cached / "best_policy.pt").exists()
    assert terrain_report.report(terrain_report.parse(["--runs", str(tmp_path / "empty")])) == 2
    with pytest.raises(SystemExit):
        terrain_report.parse(args + ["--min_seeds", "0"])


def test_a_strip_runs_the_policy_with_its_own_interface_under_the_condition():
    """A gains policy's strip on 6 cm ground: the condition's bumps and the policy's gains in the action, as the
    benchmark ran it (without them the rollout would refuse the policy)."""
    gait = "constant:" + os.path.join(terrain_report.ROOT, "agents", "tuned_gait_gains", "gait.json")
    cmd = terrain_report.strip_command("rough_6cm", gait, "strip.png")
    assert cmd[cmd.index("--task") + 1] == robustness.CONDITIONS["rough_6cm"].task
    kwargs = json.loads(cmd[cmd.index("--task_kwargs") + 1])
    assert kwargs == {**robustness.CONDITIONS["rough_6cm"].task_kwargs, "gains_in_action": True}
    plain = terrain_report.strip_command("rough_6cm", "nominal", "strip.png")
    assert json.loads(plain[plain.index("--task_kwargs") + 1]) == dict(robustness.CONDITIONS["rough_6cm"].task_kwargs)
