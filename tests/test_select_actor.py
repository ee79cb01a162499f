"""benchmarks/select_actor.py: a run's evaluation actors scored on validation episodes, the best one chosen."""

import json
import os
import subprocess
import sys

import pytest
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import select_actor  # noqa: E402
import terrain_report  # noqa: E402


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    logdir = str(tmp_path_factory.mktemp("select") / "run")
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.train", "--preset", "paper", "--task_kwargs",
                           json.dumps({"time_limit": 5.0}), "--learning_starts", "20", "--buffer_size", "400",
                           "--batch_size", "32", "--eval_episodes", "1", "--noprogress", "--total_steps", "90",
                           "--eval_every", "30", "--keep_eval_actors", "--logdir", logdir],
                          capture_output=True, text=True, timeout=300, env=dict(os.environ, MUJOCO_GL="egl"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return logdir


def test_the_chosen_actor_ranks_first_on_the_validation_episodes(run_dir, tmp_path):
    out = str(tmp_path / "sel")
    assert select_actor.main(["--run", run_dir, "--top", "1", "--episodes", "1", "--seed", "200",
                              "--conditions", "flat,push_10Ns", "--output_dir", out]) == 0
    selection = json.load(open(os.path.join(out, "selection.json")))
    steps = [c["step"] for c in selection["candidates"]]
    assert 90 in steps and 1 <= len(steps) <= 2  # the best-return evaluation and the last one
    assert selection["seeds"] == [200, 200]
    ranked = sorted(selection["candidates"], key=lambda e: terrain_report.rank_key({"result": e}))
    assert selection["chosen_step"] == ranked[0]["step"]
    for folder in (out, run_dir):  # the chosen actor's file, byte for byte, beside the run and in the output
        chosen = torch.load(os.path.join(folder, "selected_policy.pt"), weights_only=True)
        assert chosen["step"] == selection["chosen_step"]
    assert set(selection["candidates"][0]["success"]) == {"flat", "push_10Ns"}
    assert "(chosen)" in open(os.path.join(out, "selection.md")).read()


def test_bad_input_is_refused_with_the_value(run_dir, tmp_path):
    with pytest.raises(SystemExit, match="overlaps the benchmark's test seeds"):
        select_actor.main(["--run", run_dir, "--seed", "98", "--output_dir", str(tmp_path)])
    with pytest.raises(SystemExit, match="keep_eval_actors"):
        select_actor.main(["--run", str(tmp_path), "--output_dir", str(tmp_path / "o")])
    with pytest.raises(SystemExit, match="--top=0"):
        select_actor.main(["--run", run_dir, "--top", "0", "--output_dir", str(tmp_path)])
