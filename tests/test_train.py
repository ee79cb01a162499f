"""`python -m laelaps_dmc.train`: a tiny CPU run, its outputs, kill + resume, and fast failures.

Runs are short: 10-step episodes (time_limit 5 s), learning from step 50, a 1000-row buffer. One agent step costs
~60 ms of physics, so each run is ~10-25 s including the imports.
"""

import csv
import importlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import warnings

import numpy as np
import pytest
import torch
from absl import flags

from laelaps_dmc import cli, config as config_lib, load_policy, suite, train, versions
from laelaps_dmc.env.observations import flatten_observation

#: The paper's SAC (--preset paper: the mechanics under test are the loop's, not the default preset's start).
TINY = ["--preset", "paper", "--task_kwargs", json.dumps({"time_limit": 5.0}), "--learning_starts", "50",
        "--buffer_size", "1000", "--eval_episodes", "1", "--progress=false"]


def _cmd(*args):
    return [sys.executable, "-m", "laelaps_dmc.train", *args]


def _run(*args, timeout=300):
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONWARNINGS="ignore::DeprecationWarning")
    return subprocess.run(_cmd(*args), capture_output=True, text=True, timeout=timeout, env=env)


def _rows(logdir):
    with open(os.path.join(logdir, "metrics.csv"), newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    logdir = str(tmp_path_factory.mktemp("tiny") / "run")
    proc = _run("--total_steps", "120", "--logdir", logdir, "--eval_every", "60", "--checkpoint_every", "60",
                "--keep_eval_actors", *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return logdir, proc


def test_tiny_run_writes_every_output(tiny_run):
    logdir, proc = tiny_run
    assert "done: 120 steps" in proc.stdout
    for name in ("config.json", "metrics.csv", "checkpoint.pt", "policy.pt", "replay_buffer"):
        assert os.path.exists(os.path.join(logdir, name)), name
    assert not [f for f in os.listdir(logdir) if ".tmp" in f]  # atomic writes left no temporaries
    config = json.load(open(os.path.join(logdir, "config.json")))
    for key in ("task", "seed", "total_steps", "num_workers", "obs_dim", "git", "versions", "config_version"):
        assert key in config, key
    for key in ("algo", "buffer_size", "batch_size", "lr", "gamma", "tau", "learning_starts", "alpha_init",
                "target_entropy", "hidden_sizes"):
        assert key in config["learner"], key
    assert config["learner"]["algo"] == "sac"
    assert config["task"] == "trot_energy" and config["obs_dim"] == 90
    assert all(config["versions"][k] for k in ("dm-control", "mujoco", "torch", "torchrl"))
    assert config["git"]["commit"]
    rows = _rows(logdir)
    kinds = {r["kind"] for r in rows}
    assert {"episode", "update", "eval"} <= kinds
    episodes = [r for r in rows if r["kind"] == "episode"]
    assert len(episodes) >= 12  # 10-step episodes, or shorter ones ending in a fall
    for key in ("return", "steps", "distance", "energy_total", "success", "max_abs_yaw", "speed"):
        assert episodes[0][key] != "", key
    # CoT is blank exactly where the episode did not move forward (undefined), never "nan".
    for row in episodes:
        assert (row["cost_of_transport"] == "") == (float(row["distance"]) <= 0), row
        assert "nan" not in row.values()
    updates = [r for r in rows if r["kind"] == "update"]
    assert int(updates[-1]["updates"]) == 120 - 50  # one gradient step per env step after learning_starts
    assert int(updates[0]["step"]) > 50
    for key in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy"):
        assert np.isfinite(float(updates[-1][key])), key
    try:
        importlib.import_module("torch.utils.tensorboard")
        has_tb = True
    except ImportError:
        has_tb = False
    assert any(f.startswith("events.") for f in os.listdir(logdir)) == has_tb
    ckpt = torch.load(os.path.join(logdir, "checkpoint.pt"), weights_only=True)
    assert ckpt["counters"]["step"] == 120 and ckpt["replay"]["len"] == 120
    assert {"torch", "numpy", "python"} <= set(ckpt["rng"])
    assert {"actor", "critic", "alpha"} == set(ckpt["learner"]["optimizers"])
    assert any(k.startswith("target_qvalue_network_params") for k in ckpt["learner"]["loss"])


def test_policy_file_of_the_run_acts_inside_the_bounds(tiny_run):
    logdir, _ = tiny_run
    policy = load_policy(os.path.join(logdir, "policy.pt"))
    assert policy.task_name == "trot_energy" and policy.config["task"] == "trot_energy"
    env = suite.load("laelaps", policy.task_name, task_kwargs={"random": 0})
    spec = env.action_spec()
    timestep = env.reset()
    for _ in range(3):
        action = policy(timestep.observation)
        assert action.shape == (12,) and action.dtype == np.float64
        assert np.all(action >= spec.minimum) and np.all(action <= spec.maximum)
        np.testing.assert_array_equal(action, policy(flatten_observation(timestep.observation)))
        timestep = env.step(action)


def test_best_policy_is_the_actor_of_the_best_evaluation(tiny_run):
    logdir, proc = tiny_run
    evals = [r for r in _rows(logdir) if r["kind"] == "eval"]
    assert len(evals) >= 2
    best_row = max(evals, key=lambda r: float(r["return"]))  # --keep_best return, the default
    policy = load_policy(os.path.join(logdir, train.BEST_POLICY_FILE))
    data = torch.load(os.path.join(logdir, train.BEST_POLICY_FILE), weights_only=True)
    assert data["evaluation"]["criterion"] == "return"
    assert data["evaluation"]["step"] == int(best_row["step"]) == data["step"]
    assert data["evaluation"]["score"] == pytest.approx(float(best_row["return"]), rel=1e-5)
    assert policy.task_name == "trot_energy"
    assert f"best evaluation by return: step {best_row['step']}" in proc.stdout
    # The checkpoint remembers the bar, so a resumed run only replaces the file with a better evaluation.
    ckpt = torch.load(os.path.join(logdir, "checkpoint.pt"), weights_only=True)
    assert ckpt["stats"]["best_eval"]["score"] == data["evaluation"]["score"]


def test_every_evaluations_actor_is_kept_for_a_later_choice(tiny_run):
    """--keep_eval_actors: one policy file per evaluation row, named by its step, holding that evaluation; the one at
    the best evaluation's step acts as best_policy.pt does."""
    logdir, _ = tiny_run
    evals = [r for r in _rows(logdir) if r["kind"] == "eval"]
    names = sorted(os.listdir(os.path.join(logdir, "eval_actors")))
    assert names == [f"step_{int(r['step']):08d}.pt" for r in evals]
    best = torch.load(os.path.join(logdir, train.BEST_POLICY_FILE), weights_only=True)
    for row, name in zip(evals, names):
        data = torch.load(os.path.join(logdir, "eval_actors", name), weights_only=True)
        assert data["step"] == int(row["step"])
        assert data["evaluation"]["return"] == pytest.approx(float(row["return"]), rel=1e-5)
    kept = load_policy(os.path.join(logdir, "eval_actors", f"step_{best['step']:08d}.pt"))
    obs = np.random.default_rng(0).normal(size=kept.obs_dim).astype(np.float32)
    np.testing.assert_array_equal(kept(obs), load_policy(os.path.join(logdir, train.BEST_POLICY_FILE))(obs))


def test_a_best_policy_ahead_of_the_checkpoint_survives_a_resume(tiny_run, tmp_path):
    """Killed between writing best_policy.pt and the next checkpoint, the file holds a better evaluation than the
    checkpoint knows: the resumed run must not replace it with a worse one."""
    logdir, _ = tiny_run
    copy = str(tmp_path / "copy")
    shutil.copytree(logdir, copy)
    path = os.path.join(copy, train.BEST_POLICY_FILE)
    data = torch.load(path, weights_only=True)
    data["evaluation"]["score"] = 1e9  # better than any return the resumed run's evaluations can have
    torch.save(data, path)
    proc = _run("--logdir", copy, "--resume", "--total_steps", "130")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert torch.load(path, weights_only=True)["evaluation"]["score"] == 1e9
    assert torch.load(os.path.join(copy, "checkpoint.pt"), weights_only=True)["stats"]["best_eval"]["score"] == 1e9


def test_a_run_whose_replay_buffer_is_gone_resumes_and_refills_it_first(tiny_run, tmp_path):
    """A run carried to another machine without replay_buffer/: plain --resume says what to do, and
    --resume_without_replay goes on from the checkpoint's step with an empty buffer, taking no gradient step until
    the restored policy has put max(learning_starts 50, batch_size 256) rows in it; the skipped steps are not made
    up afterwards."""
    logdir, _ = tiny_run
    copy = str(tmp_path / "copy")
    shutil.copytree(logdir, copy)
    refused = _run("--logdir", copy, "--resume", "--resume_without_replay", "--total_steps", "400")
    assert refused.returncode != 0 and "still holds a replay buffer" in refused.stderr + refused.stdout
    shutil.rmtree(os.path.join(copy, train.REPLAY_DIR))
    plain = _run("--logdir", copy, "--resume", "--total_steps", "400")
    assert plain.returncode != 0 and "--resume_without_replay" in plain.stderr + plain.stdout
    assert "Traceback" not in plain.stderr
    before = torch.load(os.path.join(copy, "checkpoint.pt"), weights_only=True)["counters"]
    proc = _run("--logdir", copy, "--resume", "--resume_without_replay", "--total_steps", "400", "--eval_every", "0")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "refills 256 rows" in proc.stdout
    rows = [r for r in _rows(copy) if int(r["step"]) > before["step"] or r["kind"] == "resume"]
    assert [int(r["buffer_size"]) for r in rows if r["kind"] == "resume"][-1] == 0
    updates = [int(r["step"]) for r in rows if r["kind"] == "update" and int(r["step"]) > before["step"]]
    assert updates and min(updates) >= before["step"] + 256
    counters = torch.load(os.path.join(copy, "checkpoint.pt"), weights_only=True)["counters"]
    assert counters["step"] == 400 and counters["refill_rows"] == 0
    assert counters["skipped_updates"] > 0
    # On the new machine the run now has a buffer of its own again: a later kill resumes with --resume alone.
    again = _run("--logdir", copy, "--resume", "--total_steps", "420", "--eval_every", "0")
    assert again.returncode == 0, again.stderr[-3000:]
    # The updates after the refill keep the one-per-step schedule instead of taking the skipped ones at once.
    assert counters["updates"] - before["updates"] <= 400 - before["step"] - 256 + 10


def test_run_snapshot_carries_a_run_without_its_replay_buffer(tiny_run, tmp_path):
    """benchmarks/run_snapshot.sh: what a run needs to go on elsewhere (checkpoint, config, metrics, actors), not the
    replay buffer; a folder without a run is a clear error."""
    logdir, _ = tiny_run
    script = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "run_snapshot.sh")
    runs = tmp_path / "runs"
    runs.mkdir()
    shutil.copytree(logdir, runs / "terrain_seed0")
    proc = subprocess.run(["bash", script, str(runs), str(tmp_path / "snap")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    got = set(os.listdir(tmp_path / "snap" / "terrain_seed0"))
    assert {"checkpoint.pt", "config.json", "metrics.csv", "policy.pt", "eval_actors"} <= got
    assert train.REPLAY_DIR not in got and not [name for name in got if name.endswith(".tmp")]
    assert sorted(os.listdir(tmp_path / "snap" / "terrain_seed0" / "eval_actors")) == \
        sorted(os.listdir(os.path.join(logdir, "eval_actors")))
    empty = subprocess.run(["bash", script, str(tmp_path / "snap" / "terrain_seed0"), str(tmp_path / "x")],
                           capture_output=True, text=True)
    assert empty.returncode != 0 and "no training run" in empty.stderr


def test_evaluation_score_ranks_by_the_chosen_criterion():
    full = {"return": 120.0, "cost_of_transport": 0.95, "success": 1.0}
    cheaper_but_short = {"return": 90.0, "cost_of_transport": 0.60, "success": 0.8}
    cheaper = {"return": 110.0, "cost_of_transport": 0.90, "success": 1.0}
    score = train.evaluation_score
    assert score(full, "return") > score(cheaper, "return") > score(cheaper_but_short, "return")
    assert score(cheaper, "cost_of_transport") > score(full, "cost_of_transport")
    assert score(cheaper_but_short, "cost_of_transport") is None  # a missed goal never wins on CoT
    assert score({"return": float("nan")}, "return") is None
    assert score({"success": 1.0}, "cost_of_transport") is None  # CoT undefined: no forward motion
    assert score(full, "none") is None
    turning = {**cheaper, "max_abs_yaw": 0.14}
    assert score(turning, "cost_of_transport", max_yaw=0.1) is None and score(turning, "return", max_yaw=0.1) is None
    assert score({**turning, "max_abs_yaw": 0.09}, "cost_of_transport", max_yaw=0.1) == -0.90
    assert score(cheaper, "cost_of_transport", max_yaw=0.1) is None  # no yaw measured: it cannot qualify
    assert score(turning, "cost_of_transport") == -0.90  # no bound by default
    clipping = {**cheaper, "torque_limit_share": 0.004}  # a motor at its limit on 0.4 % of the steady ticks
    assert score(clipping, "cost_of_transport", no_torque_limit=True) is None
    assert score(clipping, "return", no_torque_limit=True) is None
    assert score({**clipping, "torque_limit_share": 0.0}, "cost_of_transport", no_torque_limit=True) == -0.90
    assert score(cheaper, "cost_of_transport", no_torque_limit=True) is None  # not measured: it cannot qualify
    assert score(clipping, "cost_of_transport") == -0.90  # no such rule by default
    with pytest.raises(ValueError, match="keep_best='speed'.*cost_of_transport"):
        score(full, "speed")


def test_bad_flags_fail_fast(tiny_run, tmp_path):
    logdir, _ = tiny_run
    t0 = time.time()
    proc = _run("--task", "gallop", "--logdir", str(tmp_path / "a"))
    assert proc.returncode != 0 and "trot_energy" in proc.stderr and "gallop" in proc.stderr
    proc = _run("--total_steps", "0", "--logdir", str(tmp_path / "b"))
    assert proc.returncode != 0 and "total_steps" in proc.stderr
    proc = _run("--task", "trot", "--logdir", logdir, "--total_steps", "10")
    assert proc.returncode == 2 and "holds a run of task 'trot_energy'" in proc.stderr, proc.stderr[-2000:]
    proc = _run("--logdir", str(tmp_path / "c"), "--resume")
    assert proc.returncode == 2 and "no checkpoint" in proc.stderr
    proc = _run("--logdir", logdir, "--resume", "--task", "trot")
    assert proc.returncode == 2 and "task='trot_energy'" in proc.stderr
    assert not os.path.exists(tmp_path / "a") and not os.path.exists(tmp_path / "b")
    assert time.time() - t0 < 120


def test_truncated_or_mismatched_checkpoint_is_a_clear_error(tiny_run, tmp_path):
    logdir, _ = tiny_run
    copy = str(tmp_path / "copy")
    shutil.copytree(logdir, copy)
    ckpt = os.path.join(copy, "checkpoint.pt")
    data = open(ckpt, "rb").read()
    with open(ckpt, "wb") as f:
        f.write(data[: len(data) // 3])
    with pytest.raises(train.TrainError, match="corrupt or truncated"):
        train.load_checkpoint(ckpt)
    proc = _run("--logdir", copy, "--resume", "--total_steps", "200")
    assert proc.returncode == 2 and "corrupt or truncated" in proc.stderr and ckpt in proc.stderr
    good = train.load_checkpoint(os.path.join(logdir, "checkpoint.pt"))
    with pytest.raises(train.TrainError, match="task 'trot_energy', not 'trot'"):
        train.check_checkpoint(good, "ckpt", task="trot")
    with pytest.raises(train.TrainError, match="observation size 90"):
        train.check_checkpoint(good, "ckpt", task="trot_energy", obs_dim=91)


def test_sigkill_after_a_checkpoint_then_resume(tmp_path):
    logdir = str(tmp_path / "run")
    # A 40-row buffer wraps before the kill, so the resume needs the checkpoint's undo log.
    args = ["--logdir", logdir, "--checkpoint_every", "30", "--eval_every", "0", "--batch_size", "16",
            *TINY[:6], "--buffer_size", "40", "--progress=false"]
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONWARNINGS="ignore::DeprecationWarning")
    stderr = open(tmp_path / "killed_run.stderr", "w+")  # a file, not a pipe nobody drains while we wait
    proc = subprocess.Popen(_cmd("--total_steps", "100000", *args), env=env, stdout=subprocess.DEVNULL,
                            stderr=stderr, text=True)
    ckpt_path = os.path.join(logdir, "checkpoint.pt")
    try:
        deadline = time.time() + 180
        while time.time() < deadline and proc.poll() is None:
            if os.path.exists(ckpt_path) and torch.load(ckpt_path, weights_only=True)["counters"]["step"] >= 60:
                break
            time.sleep(0.5)
        assert proc.poll() is None, open(tmp_path / "killed_run.stderr").read()[-3000:]
        time.sleep(1.0)  # let it write some rows after the checkpoint
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
        stderr.close()
    ckpt = torch.load(ckpt_path, weights_only=True)
    step, rb_len = ckpt["counters"]["step"], ckpt["replay"]["len"]
    assert step >= 60 and rb_len == min(step, 40)
    resumed = _run("--total_steps", str(step + 20), "--resume", *args)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"resumed {logdir} at step {step} " in resumed.stdout and f"replay buffer {rb_len} rows" in resumed.stdout
    rows = _rows(logdir)
    resume_rows = [r for r in rows if r["kind"] == "resume"]
    assert len(resume_rows) == 1
    assert int(resume_rows[0]["step"]) == step and int(resume_rows[0]["buffer_size"]) == rb_len
    before = rows[: rows.index(resume_rows[0])]
    assert max(int(r["step"]) for r in before) <= step  # the killed run's rows after the checkpoint are dropped
    final = torch.load(ckpt_path, weights_only=True)
    assert final["counters"]["step"] == step + 20 and final["counters"]["resumes"] == 1
    assert final["counters"]["updates"] == step + 20 - 50
    assert json.load(open(os.path.join(logdir, "config.json")))["resumes"][0]["step"] == step


def test_two_workers(tmp_path):
    logdir = str(tmp_path / "run")
    proc = _run("--total_steps", "60", "--num_workers", "2", "--logdir", logdir, "--eval_every", "0",
                "--checkpoint_every", "1000", *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = torch.load(os.path.join(logdir, "checkpoint.pt"), weights_only=True)
    assert ckpt["counters"]["step"] == 60 and ckpt["replay"]["len"] == 60 and ckpt["counters"]["updates"] == 10
    assert json.load(open(os.path.join(logdir, "config.json")))["num_workers"] == 2


def test_learning_curve_png(tiny_run, tmp_path):
    from laelaps_dmc import plot_training
    logdir, _ = tiny_run
    out = plot_training.plot(logdir, str(tmp_path / "curve.png"))
    assert os.path.getsize(out) > 10_000
    summary = plot_training.summary(plot_training.read_metrics(logdir))
    assert summary["steps"] == 120 and "last_eval" in summary


def test_a_run_written_before_the_typed_configs_still_resumes(tiny_run, tmp_path):
    """Rewrites a run into the pre-refactor layout (flat config.json, version-1 checkpoint with the learner's state
    at the top level, a `length` CSV column), then resumes it."""
    logdir, _ = tiny_run
    old = str(tmp_path / "old")
    shutil.copytree(logdir, old)
    config = json.load(open(os.path.join(old, "config.json")))
    flat = {**{k: v for k, v in config.items() if k not in ("learner", "config_version")}, **config["learner"]}
    flat.pop("algo")
    json.dump(flat, open(os.path.join(old, "config.json"), "w"))
    ckpt_path = os.path.join(old, "checkpoint.pt")
    ckpt = torch.load(ckpt_path, weights_only=True)
    learner = ckpt.pop("learner")
    ckpt.update(version=1, loss=learner["loss"], optimizers=learner["optimizers"])
    torch.save(ckpt, ckpt_path)
    text = open(os.path.join(old, "metrics.csv")).read().replace(",steps,", ",length,", 1)
    open(os.path.join(old, "metrics.csv"), "w").write(text)
    proc = _run("--logdir", old, "--resume", "--total_steps", "130", "--progress=false")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "resumed" in proc.stdout and "done: 130 steps" in proc.stdout
    episodes = [r for r in _rows(old) if r["kind"] == "episode"]
    assert episodes[0]["steps"] != ""  # the old column's values kept under the new name
    assert json.load(open(os.path.join(old, "config.json")))["config_version"] == 2


def test_a_checkpoint_from_a_future_version_is_a_clear_error(tiny_run, tmp_path):
    logdir, _ = tiny_run
    path = str(tmp_path / "checkpoint.pt")
    ckpt = torch.load(os.path.join(logdir, "checkpoint.pt"), weights_only=True)
    ckpt["version"] = 99
    torch.save(ckpt, path)
    with pytest.raises(train.TrainError, match="version 99; this laelaps_dmc reads versions"):
        train.load_checkpoint(path)


def test_help_exits_zero_and_lists_every_flag():
    proc = _run("--help")
    assert proc.returncode == 0, proc.stderr[-2000:]
    for flag in ("--total_steps", "--buffer_size", "--algo", "--task_kwargs", "--resume"):
        assert flag in proc.stdout


def _config(*args):
    """The RunConfig of a train command line, parsed into a fresh FlagValues (nothing runs)."""
    fv = flags.FlagValues()
    train.define_flags(fv)
    fv(["train", *args])
    return train.config_from_flags(fv)[0]


def test_frames_per_batch_default_follows_num_envs_and_num_workers():
    """--backend mjx --num_envs 4 failed: the default 10 is no multiple of 4. Not given, the default is the smallest
    multiple of the robots (mjx) or workers (mujoco) >= 10; given, it is kept, and a bad one is still an error."""
    assert _config().frames_per_batch == 10 == config_lib.FRAMES_PER_BATCH
    assert _config("--backend", "mjx", "--num_envs", "4").frames_per_batch == 12
    assert _config("--backend", "mjx", "--num_envs", "5").frames_per_batch == 10
    assert _config("--backend", "mjx", "--num_envs", "64").frames_per_batch == 64
    assert _config("--num_workers", "3").frames_per_batch == 12
    assert _config("--num_workers", "2").frames_per_batch == 10
    assert _config("--num_envs", "4").frames_per_batch == 10  # num_envs counts only with --backend mjx
    assert _config("--backend", "mjx", "--num_envs", "4", "--frames_per_batch", "8").frames_per_batch == 8
    with pytest.raises(ValueError, match=r"frames_per_batch \(10\) must be a multiple of it"):
        _config("--backend", "mjx", "--num_envs", "4", "--frames_per_batch", "10")
    with pytest.raises(ValueError, match="frames_per_batch=10 must be a multiple of num_workers=3"):
        _config("--num_workers", "3", "--frames_per_batch", "10")
    assert _config("--keep_best_max_yaw", "0.1").keep_best_max_yaw == 0.1
    assert _config("--keep_best_no_torque_limit").keep_best_no_torque_limit is True
    assert _config("--torque_limit_termination", "0.5").torque_limit_termination == 0.5
    with pytest.raises(ValueError, match=r"keep_best_max_yaw=nan must be a yaw bound >= 0 rad"):
        config_lib.RunConfig(keep_best_max_yaw=float("nan"))
    fv = flags.FlagValues()
    train.define_flags(fv)
    assert "smallest such multiple >= 10" in fv["frames_per_batch"].help


def test_a_logdir_that_is_a_file_is_a_one_line_flag_error(tmp_path):
    """It ended in a FileExistsError traceback after the environments were built."""
    path = tmp_path / "notes.txt"
    path.write_text("not a run")
    proc = _run("--logdir", str(path), "--total_steps", "10")
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0, proc.stderr[-3000:]
    assert proc.stderr.startswith(f"python -m laelaps_dmc.train: error: --logdir={str(path)!r} is not allowed; "
                                  "expected a directory for the run's files, existing or to be created, not a file")
    with pytest.raises(cli.FlagError, match=f"not a file \\({path} is\\)"):
        train.check_logdir(str(path / "run"))
    train.check_logdir(str(tmp_path / "new" / "run"))  # a directory to be created is fine
    assert path.read_text() == "not a run"


def test_run_policy_files_record_the_physics_versions(tiny_run):
    logdir, _ = tiny_run
    config = json.load(open(os.path.join(logdir, "config.json")))
    for name in (train.POLICY_FILE, train.BEST_POLICY_FILE):
        data = torch.load(os.path.join(logdir, name), weights_only=True)
        assert data["versions"] == versions.physics_versions() == \
            {k: config["versions"][k] for k in versions.PHYSICS_PACKAGES}, name


def _doctored_copy(logdir, tmp_path):
    """A copy of the run whose config.json says it was made with mujoco 0.0.0."""
    copy = str(tmp_path / "copy")
    shutil.copytree(logdir, copy)
    path = os.path.join(copy, "config.json")
    config = json.load(open(path))
    config["versions"]["mujoco"] = "0.0.0"
    json.dump(config, open(path, "w"))
    return copy


def test_resume_warns_once_when_the_run_was_made_with_another_mujoco(tiny_run, tmp_path):
    logdir, _ = tiny_run
    requested = train.RunConfig(logdir=logdir, progress=False)

    def resolve(cfg):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            train.resolve_logdir(cfg, True)
        return [w for w in caught if issubclass(w.category, versions.VersionMismatchWarning)]

    assert resolve(requested) == []  # made with the installed versions
    copy = _doctored_copy(logdir, tmp_path)
    caught = resolve(requested.replace(logdir=copy))
    assert len(caught) == 1 and str(caught[0].message).startswith(f"the run in {copy} was made with mujoco 0.0.0")
    # On the command line: one line in the errors' style, and the run goes on; config.json then records the
    # versions it runs with (versions_at_start keeps the first).
    proc = _run("--logdir", copy, "--resume", "--total_steps", "130")
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [line for line in proc.stderr.splitlines() if "0.0.0" in line]
    assert len(lines) == 1 and lines[0].startswith(f"python -m laelaps_dmc.train: warning: the run in {copy} was "
                                                   "made with mujoco 0.0.0 / dm-control "), proc.stderr[-3000:]
    assert lines[0].endswith("its numbers may not reproduce")
    config = json.load(open(os.path.join(copy, "config.json")))
    assert config["versions"]["mujoco"] == versions.physics_versions()["mujoco"]
    assert config["versions_at_start"]["mujoco"] == "0.0.0"


def test_the_progress_bar_shows_the_last_evaluation():
    """Beside tqdm's steps/s and time left: the last evaluation's CoT and goal rate, or nothing before one ran."""
    from laelaps_dmc.training.loop import eval_postfix

    assert eval_postfix({}) == {}
    assert eval_postfix({"cost_of_transport": 0.9012, "success": 0.8, "return": 12.0}) == {"eval_CoT": "0.90",
                                                                                          "goals": "80%"}
    assert eval_postfix({"cost_of_transport": None, "success": 0.0}) == {"eval_CoT": "-", "goals": "0%"}


def test_coarse_training_physics_evaluates_at_5khz_and_reports_the_transfer_gap(tmp_path):
    """--train_physics_timestep: the training episodes run at 0.4 ms, every evaluation at the task's 0.2 ms, and the
    end of the run measures the final actor at both steps."""
    from laelaps_dmc.training import build
    cfg = config_lib.RunConfig(train_physics_timestep=0.0004, logdir=str(tmp_path / "unused"))
    train_env = suite.load("laelaps", "trot_energy", task_kwargs=build.env_arguments(cfg, training=True)["task_kwargs"])
    eval_env = suite.load("laelaps", "trot_energy", task_kwargs=build.env_arguments(cfg)["task_kwargs"])
    assert train_env.physics.model.opt.timestep == pytest.approx(0.0004)
    assert eval_env.physics.model.opt.timestep == pytest.approx(0.0002)

    logdir = str(tmp_path / "run")
    proc = _run("--total_steps", "60", "--logdir", logdir, "--eval_every", "0", "--checkpoint_every", "1000",
                "--train_physics_timestep", "0.0004", *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "transfer gap" in proc.stdout
    gap = json.load(open(os.path.join(logdir, "transfer_gap.json")))
    assert gap["train_physics_timestep"] == pytest.approx(0.0004)
    assert gap["eval_physics_timestep"] == pytest.approx(0.0002)
    final_eval = [r for r in _rows(logdir) if r["kind"] == "eval"][-1]
    # The 5 kHz side is the run's own final evaluation; the 0.4 ms side is another physics, so another episode.
    assert gap["at_eval_physics_timestep"]["return"] == pytest.approx(float(final_eval["return"]))
    assert gap["at_train_physics_timestep"]["return"] != gap["at_eval_physics_timestep"]["return"]
    assert json.load(open(os.path.join(logdir, "config.json")))["train_physics_timestep"] == pytest.approx(0.0004)


def test_torque_limit_terminations_start_mid_run(tmp_path):
    """--torque_limit_termination_start 60: a random actor on the gains task hits torque limits all the time, yet
    before step 60 every terminated training episode is a fall; from the cat_start row on, episodes end at a limit
    (terminated, not fallen)."""
    logdir = str(tmp_path / "run")
    proc = _run("--task", "trot_energy_gains", "--total_steps", "120", "--logdir", logdir, "--eval_every", "0",
                "--checkpoint_every", "1000", "--torque_limit_termination", "1", "--torque_limit_termination_start",
                "60", *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _rows(logdir)
    start = [int(r["step"]) for r in rows if r["kind"] == "cat_start"]
    assert start == [60]
    episodes = [(int(r["step"]), r["terminated"] == "1" and float(r["fallen"]) == 0.0) for r in rows
                if r["kind"] == "episode"]
    assert not any(at_limit for step, at_limit in episodes if step <= 60)
    assert sum(at_limit for step, at_limit in episodes if step > 60) >= 3
    assert json.load(open(os.path.join(logdir, "config.json")))["torque_limit_termination_start"] == 60


def test_a_training_physics_timestep_that_does_not_divide_the_pv_period_is_a_flag_error(tmp_path):
    proc = _run("--total_steps", "60", "--logdir", str(tmp_path / "run"), "--train_physics_timestep", "0.0003",
                *TINY)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "--train_physics_timestep=0.0003" in proc.stderr and "whole multiple" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = _run("--logdir", str(tmp_path / "mjx"), "--backend", "mjx", "--train_physics_timestep", "0.0004", *TINY)
    assert proc.returncode == 2 and "train_physics_timestep" in proc.stderr and "Traceback" not in proc.stderr


def test_a_run_on_a_grouped_action_ships_a_policy_of_that_size_that_asks_for_its_leg_groups(tmp_path):
    """leg_groups "same": the actor acts with one (x0, y0, a); the evaluation refuses a per-leg task by name."""
    from laelaps_dmc import evaluate
    from laelaps_dmc.learning import policy as policy_lib
    logdir = str(tmp_path / "run")
    tiny = list(TINY)
    tiny[tiny.index("--task_kwargs") + 1] = json.dumps({"time_limit": 5.0, "leg_groups": "same"})
    proc = _run("--total_steps", "60", "--logdir", logdir, "--eval_every", "0", "--checkpoint_every", "1000", *tiny)
    assert proc.returncode == 0, proc.stderr[-3000:]
    path = os.path.join(logdir, "policy.pt")
    assert load_policy(path).action_dim == 3
    grouped = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0, "leg_groups": "same"})
    assert policy_lib.make_policy(path, grouped)(flatten_observation(grouped.reset().observation)).shape == (3,)
    with pytest.raises(ValueError, match=r"leg_groups='leg' \(trained with 'same'\).*\{\"leg_groups\": \"same\"\}"):
        evaluate.evaluate("trot_energy", path, episodes=1, task_kwargs={"time_limit": 1.0})
    # Evaluated grouped, its trace holds the actions as the planner took them (one triple per leg) and plots.
    report = evaluate.evaluate("trot_energy", path, episodes=1, task_kwargs={"time_limit": 1.0, "leg_groups": "same"})
    actions = np.asarray(report["episodes"][0]["trace"]["actions"])
    assert actions.shape[1] == 12 and np.all(actions.reshape(-1, 4, 3) == actions.reshape(-1, 4, 3)[:, :1])
    spec = grouped.action_spec()
    evaluate.plot([report], str(tmp_path / "evaluation.png"), spec.minimum, spec.maximum)
    assert (tmp_path / "evaluation.png").stat().st_size > 0
