"""benchmarks/training_episodes.py: the training episodes' length and goal share of a run, with its CaT setting."""

import csv
import json
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import training_episodes  # noqa: E402


def write_run(folder, episode_ends, config=None, name="metrics.csv"):
    """A metrics.csv with an update row, an eval row and one episode row per (step, success)."""
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, name)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["kind", "step", "success", "loss_qvalue"])
        w.writeheader()
        w.writerow({"kind": "update", "step": 100, "success": "", "loss_qvalue": 3.0})
        for step, success in episode_ends:
            w.writerow({"kind": "episode", "step": step, "success": success, "loss_qvalue": ""})
        w.writerow({"kind": "eval", "step": 3000, "success": 1.0, "loss_qvalue": ""})
    if config is not None:
        cfg_name = "config.json" if name == "metrics.csv" else name.replace("metrics.csv", "config.json")
        with open(os.path.join(folder, cfg_name), "w") as f:
            json.dump(config, f)
    return path


def test_length_and_goal_share_count_the_episodes_after_the_start_only(tmp_path):
    # Before step 2000 (the critic-only start): long episodes that must not count.
    path = write_run(str(tmp_path / "run"), [(1000, 1.0), (1900, 1.0), (2010, 0.0), (2016, 0.0), (2022, 1.0),
                                              (2028, 0.0)])
    s = training_episodes.episode_summary(path, after=2000)
    assert s == {"episodes": 4, "length": pytest.approx(6.0), "goal_share": pytest.approx(0.25)}
    assert training_episodes.episode_summary(path, after=2025) is None  # one episode: no length


def test_report_names_each_runs_cat_setting_and_lists_cat_runs_first(tmp_path, capsys):
    write_run(str(tmp_path / "a" / "free"), [(2100, 1.0), (2125, 1.0), (2150, 1.0)], {"torque_limit_termination": 0.0})
    write_run(str(tmp_path / "b"), [(2010, 0.0), (2015, 0.0), (2020, 0.0)],
              {"torque_limit_termination": 0.5, "torque_limit_termination_start": 6000}, name="x_seed0_metrics.csv")
    assert training_episodes.main([str(tmp_path)]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| /")]
    assert len(rows) == 2
    assert "x_seed0_metrics.csv | 0.5 (6000) | 3 | 5.0 | 0.0% |" in rows[0]
    assert "free/metrics.csv | off | 3 | 25.0 | 100.0% |" in rows[1]


def test_a_missing_path_is_a_one_line_error(tmp_path):
    with pytest.raises(SystemExit, match="no such file or folder"):
        training_episodes.main([str(tmp_path / "nowhere")])
