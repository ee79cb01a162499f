"""TensorBoard logging of `python -m laelaps_dmc.train`: event files are written and every scalar reads
back, with the same steps and values as metrics.csv.

Needs the `tensorboard` extra; skipped without it. One tiny run: 40 agent steps of 10-step episodes (time_limit
5 s), learning from step 20, final evaluation of one episode; ~10 s.
"""

import csv
import json
import math
import os
import subprocess
import sys
from collections import defaultdict

import pytest

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

#: CSV columns that are not TensorBoard scalars (row identity, counters MetricsLog leaves out, the wall clock).
NOT_SCALARS = ("kind", "step", "updates", "episodes", "wall_time")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    logdir = str(tmp_path_factory.mktemp("tb") / "run")
    cmd = [sys.executable, "-m", "laelaps_dmc.train", "--total_steps", "40", "--logdir", logdir,
           "--task_kwargs", json.dumps({"time_limit": 5.0}), "--learning_starts", "20", "--buffer_size", "1000",
           "--batch_size", "16", "--eval_every", "0", "--eval_episodes", "1", "--progress=false", "--preset", "paper"]
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONWARNINGS="ignore::DeprecationWarning")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    events = EventAccumulator(logdir, size_guidance={"scalars": 0})  # 0: keep every event
    events.Reload()
    with open(os.path.join(logdir, "metrics.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    return logdir, events, rows


def _csv_series(rows):
    """{"kind/column": [(step, value), ...]} of every non-blank numeric cell of metrics.csv, in file order."""
    series = defaultdict(list)
    for row in rows:
        for column, cell in row.items():
            if column not in NOT_SCALARS and cell not in ("", None):
                series[f"{row['kind']}/{column}"].append((int(row["step"]), float(cell)))
    return series


def test_event_file_is_written(run):
    logdir, events, _ = run
    assert [f for f in os.listdir(logdir) if f.startswith("events.out.tfevents.")]
    tags = set(events.Tags()["scalars"])
    for tag in ("episode/return", "episode/cost_of_transport", "episode/energy_total", "update/loss_actor",
                "update/loss_qvalue", "update/alpha", "eval/return", "eval/distance"):
        assert tag in tags, sorted(tags)


def test_every_scalar_reads_back_as_in_metrics_csv(run):
    _, events, rows = run
    expected = _csv_series(rows)
    tags = set(events.Tags()["scalars"])
    # Every CSV series is there, the flags (success, fallen) as 0/1 so that success-rate curves can be drawn.
    assert tags == set(expected), sorted(tags ^ set(expected))
    assert "episode/success" in tags and "episode/fallen" in tags
    for tag in tags:
        points = expected[tag]
        logged = [(e.step, e.value) for e in events.Scalars(tag)]
        assert [s for s, _ in logged] == [s for s, _ in points], tag
        for (_, got), (_, want) in zip(logged, points):
            # the CSV keeps 6 significant digits (<= 5e-6 relative), TensorBoard a float32
            assert (math.isnan(got) and math.isnan(want)) or math.isclose(got, want, rel_tol=1e-5, abs_tol=1e-9), \
                (tag, got, want)
    # The run really logged learning: 20 updates after learning_starts 20, in blocks of 10 steps.
    assert [s for s, _ in expected["update/loss_qvalue"]] == [30, 40]
    assert len(expected["episode/return"]) >= 4 and len(expected["eval/return"]) == 1
