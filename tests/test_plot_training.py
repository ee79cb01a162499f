"""plot_training: metrics.csv from the metric schema (blank CoT, old `length` column), the CLI and its errors."""

import csv
import math
import os
import subprocess
import sys

import pytest
from absl import flags

from laelaps_dmc import cli, plot_training
from laelaps_dmc.env import metrics as metrics_lib
from laelaps_dmc.learning.run_log import csv_columns

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _write_run(logdir, n=30, rename=None):
    """A metrics.csv like train's: n episodes (every third without forward motion: blank CoT), two evals, a resume.

    `rename` maps a column to the name an older run used (e.g. steps -> length)."""
    os.makedirs(logdir, exist_ok=True)
    rename = rename or {}
    with open(os.path.join(logdir, "metrics.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[rename.get(c, c) for c in csv_columns(["loss_actor"])])
        writer.writeheader()

        def write(row):  # today's names; an old run's file gets its old ones
            writer.writerow({rename.get(k, k): v for k, v in row.items()})

        for i in range(n):
            moved = i % 3 != 0
            row = {"kind": "episode", "step": 10 * (i + 1), "episodes": i + 1, "return": float(i),
                   "distance": 0.1 * i if moved else -0.05, "cost_of_transport": 2.0 + 0.1 * i if moved else "",
                   "success": 0, "fallen": int(not moved), "speed": 0.01 * i, "steps": 10}
            write(row)
            if i == 14:
                write({"kind": "update", "step": 150, "loss_actor": 0.5})
                write({"kind": "eval", "step": 150, "return": 20.0, "distance": 1.0,
                       "cost_of_transport": "", "steps": 10, "energy_total": 5.0, "success": 0})
                write({"kind": "resume", "step": 150})
        write({"kind": "eval", "step": 10 * n, "return": 30.0, "distance": 2.0, "cost_of_transport": 3.0,
               "steps": 10, "energy_total": 8.0, "success": 1})
    return logdir


def _cli(*args):
    fv = flags.FlagValues()
    plot_training.define_flags(fv)
    logdir = cli.no_positional_args(fv(["plot_training", *args]), allowed=1)
    return plot_training.run(fv, *logdir)


def _tool(*args):
    return subprocess.run([sys.executable, "-m", "laelaps_dmc.plot_training", *args], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)


def test_columns_come_from_the_metric_schema():
    assert "steps" in metrics_lib.EPISODE_KEYS and "cost_of_transport" in metrics_lib.EPISODE_KEYS


@pytest.mark.parametrize("rename", [None, {"steps": "length"}])
def test_read_metrics_blank_cot_is_missing_and_length_reads_as_steps(tmp_path, rename):
    rows = plot_training.read_metrics(_write_run(str(tmp_path / "run"), rename=rename))
    episodes = rows["episode"]
    assert len(episodes) == 30 and all(r["steps"] == 10 for r in episodes) and "length" not in episodes[0]
    assert sum(math.isnan(r["cost_of_transport"]) for r in episodes) == 10
    s = plot_training.summary(rows, last=6)
    assert s["steps"] == 300 and s["episodes"] == 30 and s["train_last6_steps"] == 10
    # The last 6 episodes are i = 24..29; 24 and 27 have no CoT.
    assert s["train_last6_cost_of_transport"] == pytest.approx(2.0 + 0.1 * (25 + 26 + 28 + 29) / 4)
    assert s["best_eval"]["return"] == 30.0 and s["best_eval"]["cost_of_transport"] == 3.0
    assert math.isnan(rows["eval"][0]["cost_of_transport"])
    assert s["last_eval"]["steps"] == 10 and s["last_eval"]["energy_total"] == 8.0


def test_task_metric_undefined_cot_is_missing_too(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text(f"kind,step,return,cost_of_transport\nepisode,10,1.0,{metrics_lib.COT_UNDEFINED}\n"
                    "episode,20,2.0,nan\nepisode,30,3.0,1.5\n")
    cot = [r["cost_of_transport"] for r in plot_training.read_metrics(str(path))["episode"]]
    assert math.isnan(cot[0]) and math.isnan(cot[1]) and cot[2] == 1.5


def test_cli_writes_the_png_and_prints_the_summary(tmp_path, capsys):
    logdir = _write_run(str(tmp_path / "run"))
    assert _cli(logdir, "--window", "5", "--title", "tiny") == 0
    assert os.path.getsize(os.path.join(logdir, "learning_curve.png")) > 10_000
    out = capsys.readouterr().out
    assert "wrote" in out and "train_last20_cost_of_transport" in out
    png = str(tmp_path / "curve.png")
    assert _cli(os.path.join(logdir, "metrics.csv"), "--out", png) == 0 and os.path.getsize(png) > 10_000
    png = tmp_path / "figures" / "new" / "curve.png"  # missing directories are created, as by every tool
    assert _cli(logdir, "--out", str(png)) == 0 and png.stat().st_size > 10_000


@pytest.mark.parametrize("args,match", [
    ([], "no LOGDIR given"),
    (["a", "b"], "unexpected arguments: b"),
    (["{run}", "--window", "0"], r"--window=0 is not allowed; expected an integer >= 1"),
])
def test_bad_command_lines(tmp_path, args, match):
    run = _write_run(str(tmp_path / "run"))
    with pytest.raises(cli.FlagError, match=match):
        _cli(*[a.format(run=run) for a in args])


def test_missing_logdir_or_metrics_is_one_line_exit_2(tmp_path):
    for path, match in ((tmp_path / "nope", "no such directory or file"), (tmp_path, "no metrics.csv in")):
        proc = _tool(str(path))
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("python -m laelaps_dmc.plot_training: error: "), proc.stderr
        assert str(path) in lines[0] and match in lines[0] and "laelaps_dmc.train --logdir" in lines[0]


def test_help_exits_0():
    proc = _tool("--help")
    assert proc.returncode == 0, proc.stderr
    assert "LOGDIR" in proc.stdout and "--window" in proc.stdout
