"""benchmarks/from_scratch_report.py: the race's reading of a run, which runs count, the issue's verdict per seed,
the median, and the shipped agent's files and commands."""

import csv
import json
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import from_scratch_report as fsr  # noqa: E402
from laelaps_dmc import config as config_lib, evaluate  # noqa: E402

COLUMNS = "kind,step,return,distance,cost_of_transport,success,train_seconds\n"


def metrics_csv(evals):
    """A metrics.csv with a few training episodes and the (minutes, CoT, success) evaluations."""
    rows = [f"episode,{10 * i},50.0,1.0,3.0,0,\n" for i in range(1, 4)]
    rows += [f"eval,{1000 * (i + 1)},60.0,4.0,{'' if c is None else c},{s},{60 * m}\n"
             for i, (m, c, s) in enumerate(evals)]
    return COLUMNS + "".join(rows)


def fake_run(root, seed, evals, minutes=60):
    d = root / f"sac_same_cot_seed{seed}"
    d.mkdir(parents=True)
    cfg = config_lib.RunConfig(task="trot_cot", seed=seed, logdir=str(d), task_kwargs={"leg_groups": "same"},
                               total_steps=10_000_000, max_train_seconds=60.0 * minutes, eval_every=0,
                               eval_every_seconds=300.0, eval_episodes=5, keep_best="cost_of_transport",
                               learner=config_lib.LearnerConfig(target_entropy=-9.0))
    (d / "config.json").write_text(json.dumps({**cfg.to_dict(), "action_low": [-0.1, -0.58, 0.0]}))
    (d / "metrics.csv").write_text(metrics_csv(evals))
    (d / "best_policy.pt").write_bytes(b"copied, not read: the evaluation below is cached")
    return d


def result(cot, success=1.0, yaw=0.05):
    return {"label": "x", "summary": {"cost_of_transport": {"mean": cot}, "success": {"mean": success},
                                      "max_abs_yaw": {"mean": yaw}, "speed": {"mean": 0.36}},
            "ci95": {"cost_of_transport": {"low": None if cot is None else cot - 0.01,
                                           "high": None if cot is None else cot + 0.01}}}


def test_the_race_reading_is_the_first_evaluation_at_the_target_and_the_lowest_cot_with_every_goal():
    evals = [{"step": 1, "minutes": 5, "cost_of_transport": 0.8, "success": 0.6},  # not every goal
             {"step": 2, "minutes": 10, "cost_of_transport": 1.5, "success": 1.0},
             {"step": 3, "minutes": 15, "cost_of_transport": 1.1, "success": 1.0},
             {"step": 4, "minutes": 20, "cost_of_transport": None, "success": 1.0},
             {"step": 5, "minutes": 25, "cost_of_transport": 0.95, "success": 1.0}]
    r = fsr.race_reading(evals)
    assert r["first_at_target"]["step"] == 3 and r["kept"]["step"] == 5
    assert fsr.race_reading(evals[:2])["first_at_target"] is None
    assert fsr.race_reading(evals[:1]) == {"first_at_target": None, "kept": None}


@pytest.mark.parametrize("cot, success, kept_minutes, met, moonshot", [
    (1.19, 1.0, 60, True, False), (0.95, 1.0, 119, True, True), (1.21, 1.0, 30, False, False),
    (0.90, 0.9, 30, False, False), (0.90, 1.0, 125, False, False), (None, 0.0, 30, False, False)])
def test_the_verdict_is_every_goal_at_cot_1_2_from_an_actor_kept_within_2_hours(cot, success, kept_minutes, met,
                                                                                 moonshot):
    row = {"result": result(cot, success), "race": {"kept": {"minutes": kept_minutes, "step": 1}}}
    v = fsr.verdict(row)
    assert (v["met"], v["moonshot"]) == (met, moonshot)


def test_the_median_is_the_middle_seed_by_unseen_cot():
    rows = [{"seed": s, "result": result(c)} for s, c in ((0, 1.1), (1, 0.9), (2, None), (3, 1.0))]
    assert fsr.median_row(rows)["seed"] == 3  # 0.9, 1.0 | 1.1, None: the better of the middle two
    assert fsr.median_row(rows[:3])["seed"] == 0


def test_runs_count_at_their_budget_and_the_report_ships_the_median_with_its_commands(tmp_path, capsys):
    runs, results, agents = tmp_path / "runs", tmp_path / "results", tmp_path / "agents"
    cots = {0: 0.93, 1: 0.98, 2: 1.05}
    for seed, cot in cots.items():
        fake_run(runs, seed, [(5, 1.3, 1), (30, cot, 1), (60, cot + 0.1, 1)])
    fake_run(runs, 3, [(5, 2.0, 1)])  # still training: left out
    found = fsr.find_runs(str(runs), "sac_same_cot")
    assert [(r["seed"], r["finished"]) for r in found] == [(0, True), (1, True), (2, True), (3, False)]
    # A real evaluation report (one short episode) as the cached result of each seed, with its CoT set.
    real = evaluate.evaluate("trot_energy", "nominal", 1, 100, task_kwargs={"time_limit": 1.0})
    for seed, cot in cots.items():
        d = results / f"sac_same_cot_seed{seed}" / "evaluation"
        d.mkdir(parents=True)
        cached = json.loads(json.dumps(real))
        cached["summary"]["cost_of_transport"]["mean"] = cot
        cached["ci95"]["cost_of_transport"].update(low=cot - 0.01, high=cot + 0.01)
        cached["summary"]["success"]["mean"] = 1.0
        (d / "report.json").write_text(json.dumps([cached]))
        for name in ("config.json", "metrics.csv", "best_policy.pt"):
            (d.parent / name).write_bytes((runs / f"sac_same_cot_seed{seed}" / name).read_bytes())
    results_csv = tmp_path / "results.csv"
    results_csv.write_text("campaign,trial\nvariants,trot_sac_seed0\n")  # another campaign's row: kept
    args = ["--runs", str(runs), "--config", "sac_same_cot", "--results_dir", str(results),
            "--agents_dir", str(agents), "--results_csv", str(results_csv), "--ship"]
    assert fsr.report(fsr.parse(args)) == 0
    with open(results_csv, newline="") as f:
        csv_rows = list(csv.DictReader(f))
    assert [(r["campaign"], r["trial"]) for r in csv_rows] == [("variants", "trot_sac_seed0")] + [
        ("from_scratch_race", f"sac_same_cot_seed{s}") for s in cots]
    for r in csv_rows[1:]:  # each seed's unseen CoT and its kept actor's step (the 30-minute evaluation)
        assert float(r["cost_of_transport"]) == cots[int(r["seed"])] and r["steps"] == "2000"
        assert r["task"] == "trot_cot" and r["preset"] == "sac_same_cot" and r["eval_seeds"] == "100-100"
        assert float(r["train_seconds"]) == 1800.0 and "nan" not in "".join(r.values()).lower()
    out = capsys.readouterr().out
    assert "met on 3 of 3 seeds; moonshot (<= 0.95) on 1" in out and "Shipped" in out
    agent = agents / fsr.AGENT_NAME
    for name in ("policy.pt", "config.json", "metrics.csv", "learning_curve.png", "evaluation.json",
                 "evaluation.png", "report.md", "README.md"):
        assert (agent / name).exists(), name
    readme = (agent / "README.md").read_text()
    assert "seed 1" in readme.splitlines()[0]  # the median: 0.93, 0.98, 1.05
    # The preset is the race's configuration, so the retrain command needs only the budget the run had.
    assert "python -m laelaps_dmc.train --preset=from_scratch --seed=1" in readme
    assert "--task" not in readme.split("Retrain with")[1].splitlines()[0]
    assert (results / "sac_same_cot_report.md").exists()


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(SystemExit):
        fsr.parse(["--runs", str(tmp_path / "missing"), "--config", "sac_same_cot"])
    with pytest.raises(SystemExit):
        fsr.parse(["--runs", str(tmp_path), "--config", "../x"])
    with pytest.raises(SystemExit):
        fsr.parse(["--runs", str(tmp_path), "--config", "sac_same_cot", "--task", "walk"])
    with pytest.raises(SystemExit, match="no finished"):
        fsr.report(fsr.parse(["--runs", str(tmp_path), "--config", "sac_same_cot"]))
