"""Learners behind one interface (SAC, CrossQ, DroQ), the action prior, and stopping a run by any signal."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from laelaps_dmc.learning import action_prior
from laelaps_dmc import load_policy, suite
from laelaps_dmc.learning import policy as policy_lib
from laelaps_dmc.learning import torchrl_env
from laelaps_dmc.learning.config import LearnerConfig

TINY = ["--preset", "paper", "--task_kwargs", json.dumps({"time_limit": 5.0}), "--learning_starts", "20",
        "--buffer_size", "400", "--batch_size", "32", "--eval_episodes", "1", "--eval_every", "0", "--noprogress"]


def _env():
    return dict(os.environ, MUJOCO_GL="egl")


def _run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "laelaps_dmc.train", *args], capture_output=True, text=True,
                          timeout=timeout, env=_env())


@pytest.mark.parametrize("algo", ["crossq", "droq"])
def test_tiny_run_of_each_algorithm_writes_a_usable_policy(tmp_path, algo):
    logdir = str(tmp_path / algo)
    proc = _run("--algo", algo, "--total_steps", "40", "--logdir", logdir, "--checkpoint_every", "20", *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "DeprecationWarning" not in proc.stderr and "\x1b[" not in proc.stderr  # quiet starts
    config = json.load(open(os.path.join(logdir, "config.json")))
    assert config["learner"]["algo"] == algo and config["algorithm"].lower().startswith(algo[:4])
    if algo == "crossq":  # the algorithm's own defaults were applied
        assert config["learner"]["policy_delay"] == 3 and config["learner"]["adam_beta1"] == 0.5
    else:
        assert config["learner"]["dropout"] == 0.01 and config["learner"]["utd_ratio"] > 1
    policy = load_policy(os.path.join(logdir, "policy.pt"))
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0})
    spec = env.action_spec()
    action = policy(env.reset().observation)
    assert np.all(action >= spec.minimum) and np.all(action <= spec.maximum)
    ckpt = torch.load(os.path.join(logdir, "checkpoint.pt"), weights_only=True)
    assert ckpt["version"] == 2 and ckpt["learner"]["updates"] == ckpt["counters"]["updates"] > 0
    rows = open(os.path.join(logdir, "metrics.csv")).read()
    assert "nan" not in rows.lower()


@pytest.mark.parametrize("algo", ["crossq", "droq"])
def test_sigkill_and_resume_for_each_algorithm(tmp_path, algo):
    logdir = str(tmp_path / algo)
    args = ["--algo", algo, "--logdir", logdir, "--checkpoint_every", "20", *TINY]
    proc = subprocess.Popen([sys.executable, "-m", "laelaps_dmc.train", "--total_steps", "100000", *args],
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt_path = os.path.join(logdir, "checkpoint.pt")
    try:
        deadline = time.time() + 240
        while time.time() < deadline and proc.poll() is None:
            if os.path.exists(ckpt_path) and torch.load(ckpt_path, weights_only=True)["counters"]["step"] >= 40:
                break
            time.sleep(0.5)
        assert proc.poll() is None
    finally:
        proc.kill()
        proc.wait(30)
    step = torch.load(ckpt_path, weights_only=True)["counters"]["step"]
    resumed = _run("--total_steps", str(step + 10), "--resume", *args)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    final = torch.load(ckpt_path, weights_only=True)
    assert final["counters"]["step"] == step + 10 and final["counters"]["resumes"] == 1
    assert final["learner"]["updates"] == final["counters"]["updates"]


@pytest.mark.parametrize("sig,target,workers", [(signal.SIGINT, "group", 2), (signal.SIGTERM, "main", 2),
                                                (signal.SIGTERM, "group", 1), (signal.SIGINT, "main", 1)])
def test_every_way_of_stopping_ends_with_a_checkpoint(tmp_path, sig, target, workers):
    logdir = str(tmp_path / "run")
    args = ["--total_steps", "100000", "--logdir", logdir, "--num_workers", str(workers), "--checkpoint_every",
            "100000", *TINY]
    proc = subprocess.Popen([sys.executable, "-m", "laelaps_dmc.train", *args], env=_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    metrics = os.path.join(logdir, "metrics.csv")
    try:
        deadline = time.time() + 240
        while time.time() < deadline and proc.poll() is None:  # wait until it learns (past learning_starts)
            if os.path.exists(metrics) and ",update," in "," + open(metrics).read().replace("\n", ",\n,"):
                break
            time.sleep(0.5)
        assert proc.poll() is None, proc.stderr.read()[-3000:]
        sent = time.time()
        if target == "group":
            os.killpg(proc.pid, sig)  # Ctrl-C in a terminal, or `kill -- -PGID`
        else:
            os.kill(proc.pid, sig)
        out, err = proc.communicate(timeout=60)
        stopped_in = time.time() - sent
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err[-3000:]
    assert "stopped by signal" in out and stopped_in < 30
    assert "Traceback" not in err and "terminate called" not in err
    ckpt = torch.load(os.path.join(logdir, "checkpoint.pt"), weights_only=True)
    assert ckpt["counters"]["step"] > 20
    load_policy(os.path.join(logdir, "policy.pt"))


# ------------------------------------------------------------------------------------------------ action prior


def test_action_prior_maps_zero_to_the_gait_and_stays_inside_the_bounds():
    env = suite.load("laelaps", "trot_energy")
    spec = env.action_spec()
    low, high, gait = spec.minimum, spec.maximum, env.task.nominal_action
    np.testing.assert_allclose(action_prior.to_physical(np.zeros(12), low, high, gait), gait)
    np.testing.assert_allclose(action_prior.to_physical(np.ones(12), low, high, gait), high)
    np.testing.assert_allclose(action_prior.to_physical(-np.ones(12), low, high, gait), low)
    u = np.random.default_rng(0).uniform(-1, 1, (200, 12))
    a = action_prior.to_physical(u, low, high, gait)
    assert np.all(a >= low) and np.all(a <= high)
    np.testing.assert_allclose(action_prior.to_normalized(a, low, high, gait), u, atol=1e-12)
    np.testing.assert_allclose(action_prior.to_physical(np.zeros(12), low, high, None), (low + high) / 2)
    with pytest.raises(ValueError, match="strictly inside"):
        action_prior.check(np.where(np.arange(12) == 2, high, gait), low, high)


def test_the_symmetric_map_moves_the_action_as_far_either_way_and_meets_the_near_bound_inside_tanh():
    """The gait-plus-gains' knee Kp sits 3.4 N m/rad above its 600 bound, 4397 below its 5000 one: piecewise, u = -0.5
    moves it 1.7 N m/rad and u = +0.5 2198; symmetric, both 2198 (the lower one clipped at the bound, met at u =
    -3.4 / 4397)."""
    low, high = np.array([600.0, -0.10]), np.array([5000.0, 0.10])
    prior = np.array([603.4, 0.0])
    u = np.array([[-0.5, -0.5], [0.5, 0.5]])
    piecewise = action_prior.to_physical(u, low, high, prior)
    np.testing.assert_allclose(piecewise - prior, [[-1.7, -0.05], [2198.3, 0.05]])
    symmetric = action_prior.to_physical(u, low, high, prior, "symmetric")
    np.testing.assert_allclose(symmetric, [[600.0, -0.05], [603.4 + 2198.3, 0.05]])  # the middle entry: unchanged
    np.testing.assert_allclose(action_prior.to_physical(np.zeros(2), low, high, prior, "symmetric"), prior)
    np.testing.assert_allclose(action_prior.to_physical(np.ones(2), low, high, prior, "symmetric"), high)
    np.testing.assert_allclose(action_prior.to_physical(-np.ones(2), low, high, prior, "symmetric"), low)
    edge = -3.4 / 4396.6
    np.testing.assert_allclose(action_prior.to_physical([edge, 0.0], low, high, prior, "symmetric")[0], 600.0)
    np.testing.assert_allclose(action_prior.to_normalized(low, low, high, prior, "symmetric"), [edge, -1.0])
    with pytest.raises(ValueError, match="prior map 'mirror': not one of piecewise, symmetric"):
        action_prior.to_physical(u, low, high, prior, "mirror")
    with pytest.raises(ValueError, match="prior_map='symmetric' maps the agent's action around an action prior"):
        LearnerConfig(prior_map="symmetric")  # the box prior has no prior to map around
    with pytest.raises(ValueError, match="prior_map='mirror' must be one of piecewise, symmetric"):
        LearnerConfig(action_prior="tuned", prior_map="mirror")


def test_the_symmetric_torchrl_transform_and_policy_file_map_alike(tmp_path):
    env0 = suite.load("laelaps", "trot_energy")
    spec = env0.action_spec()
    prior = action_prior.resolve("tuned", spec.minimum, spec.maximum)  # x0 and a in corners of the box
    env = torchrl_env.make_env("trot_energy", 0, action_prior=prior.tolist(), prior_map="symmetric")
    transform = env.transform[-4]
    u = torch.tensor(np.random.default_rng(2).uniform(-1, 1, (50, 12)), dtype=torch.float32)
    want = action_prior.to_physical(u.numpy(), spec.minimum, spec.maximum, prior, "symmetric")
    np.testing.assert_allclose(transform._inv_apply_transform(u).numpy(), want, atol=1e-5)
    assert np.isclose(want, spec.minimum).any()  # clipped at the near bound
    mlp = torch.nn.Sequential(torch.nn.Linear(90, 4), torch.nn.ReLU(), torch.nn.Linear(4, 24))
    data = policy_lib.policy_data(task_name="trot_energy", obs_dim=90, action_dim=12, observation_keys=[],
                                  action_low=spec.minimum, action_high=spec.maximum, actor_mlp=mlp, hidden_sizes=[4],
                                  activation="relu", config={}, step=0, prior=prior, prior_map="symmetric")
    torch.save(data, tmp_path / "policy.pt")
    policy = load_policy(tmp_path / "policy.pt")
    obs = np.random.default_rng(3).normal(size=90).astype(np.float32)
    u_policy = np.tanh(policy.loc(obs))
    np.testing.assert_allclose(policy(obs), transform._inv_apply_transform(
        torch.tensor(u_policy, dtype=torch.float32)).numpy(), atol=1e-5)
    del data["action_prior_map"]  # a file written before the map was recorded maps piecewise
    assert policy_lib.Policy(data).action_prior_map == "piecewise"


def test_the_torchrl_transform_and_the_policy_file_use_the_same_prior(tmp_path):
    gait_file = tmp_path / "gait.json"
    env0 = suite.load("laelaps", "trot_energy")
    gait = env0.task.nominal_action + np.tile([0.01, 0.0, -0.01], 4)
    gait_file.write_text(json.dumps({"action": gait.tolist()}))
    spec = env0.action_spec()
    prior = action_prior.resolve(str(gait_file), spec.minimum, spec.maximum)
    env = torchrl_env.make_env("trot_energy", 0, action_prior=prior.tolist())
    transform = env.transform[-4]
    assert isinstance(transform, torchrl_env.PriorActionScaling)
    u = torch.tensor(np.random.default_rng(1).uniform(-1, 1, 12), dtype=torch.float32)
    np.testing.assert_allclose(transform._inv_apply_transform(u).numpy(),
                               action_prior.to_physical(u.numpy(), spec.minimum, spec.maximum, prior), atol=1e-6)
    # A policy whose loc is 0 acts the prior.
    mlp = torch.nn.Sequential(torch.nn.Linear(90, 4), torch.nn.ReLU(), torch.nn.Linear(4, 24))
    torch.nn.init.zeros_(mlp[2].weight)
    torch.nn.init.zeros_(mlp[2].bias)
    data = policy_lib.policy_data(task_name="trot_energy", obs_dim=90, action_dim=12, observation_keys=[],
                                  action_low=spec.minimum, action_high=spec.maximum, actor_mlp=mlp, hidden_sizes=[4],
                                  activation="relu", config={}, step=0, prior=prior)
    policy = policy_lib.Policy(data)
    np.testing.assert_allclose(policy(np.zeros(90, np.float32)), gait, atol=1e-12)
    with pytest.raises(FileNotFoundError, match="action_prior="):
        action_prior.resolve(str(tmp_path / "missing.json"), spec.minimum, spec.maximum)


def test_a_prior_on_a_bound_is_moved_just_inside_and_the_tuned_gait_is_left_alone():
    env = suite.load("laelaps", "trot_energy_gains")
    spec = env.action_spec()
    nominal = env.task.nominal_action
    assert nominal[15] == spec.minimum[15]  # the default knee Kv is the gain box's lower bound
    prior = action_prior.resolve("nominal", spec.minimum, spec.maximum, nominal)
    margin = action_prior.BOUND_MARGIN * (spec.maximum - spec.minimum)
    np.testing.assert_allclose(prior[15], spec.minimum[15] + margin[15])
    np.testing.assert_array_equal(prior[:15], nominal[:15])
    # Both halves of the map still reach their bound: u = -1 gives the lower one.
    np.testing.assert_allclose(action_prior.to_physical(-np.ones(16), spec.minimum, spec.maximum, prior), spec.minimum)
    spec12 = suite.load("laelaps", "trot_energy").action_spec()
    tuned = np.asarray(json.load(open(action_prior.TUNED_GAIT_FILE))["action"])
    np.testing.assert_array_equal(action_prior.resolve("tuned", spec12.minimum, spec12.maximum), tuned)
    # On a gains task (16 numbers) `tuned` is the gait tuned with its gains, so the default preset runs there too.
    spec16 = suite.load("laelaps", "trot_energy_gains").action_spec()
    gains = np.asarray(json.load(open(action_prior.TUNED_GAINS_FILE))["action"])
    np.testing.assert_allclose(action_prior.resolve("tuned", spec16.minimum, spec16.maximum), gains, rtol=1e-9)
    with pytest.raises(ValueError, match="actions of \\[12, 16\\] numbers; this action has 3"):
        action_prior.resolve("tuned", np.zeros(3), np.ones(3))


def test_a_wall_clock_budget_stops_the_run_with_its_final_evaluation(tmp_path):
    logdir = str(tmp_path / "run")
    proc = _run("--total_steps", "100000", "--max_train_seconds", "6", "--eval_every_seconds", "3", "--logdir",
                logdir, *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = torch.load(os.path.join(logdir, "checkpoint.pt"), weights_only=True)
    assert 6 <= ckpt["counters"]["train_seconds"] < 120 and ckpt["counters"]["step"] < 100000
    rows = [line.split(",") for line in open(os.path.join(logdir, "metrics.csv")).read().splitlines()]
    header, evals = rows[0], [r for r in rows[1:] if r[0] == "eval"]
    seconds = [float(r[header.index("train_seconds")]) for r in evals]
    assert seconds and seconds[-1] >= 6 and seconds == sorted(seconds)
    assert "done:" in proc.stdout


@pytest.mark.parametrize("algo", ["sac", "crossq"])
def test_a_shrunk_actor_init_starts_the_untrained_policy_at_the_tuned_gait(algo):
    from laelaps_dmc.learning import learners
    from laelaps_dmc.config import LearnerConfig
    spec = suite.load("laelaps", "trot_energy").action_spec()
    prior = action_prior.resolve("tuned", spec.minimum, spec.maximum)
    gait = json.load(open(action_prior.TUNED_GAIT_FILE))["action"]
    np.testing.assert_allclose(prior, gait)
    env = torchrl_env.make_env("trot_energy", 0, action_prior=prior.tolist())
    obs = torch.as_tensor(np.random.default_rng(2).normal(size=(64, torchrl_env.flat_observation_dim(env))),
                          dtype=torch.float32)
    torch.manual_seed(0)
    shrunk = learners.make_learner(LearnerConfig(algo=algo, actor_init_scale=0.01), env).actor_mlp().eval()
    torch.manual_seed(0)
    default = learners.make_learner(LearnerConfig(algo=algo), env).actor_mlp().eval()
    n = spec.shape[0]
    with torch.no_grad():
        u_shrunk, u_default = torch.tanh(shrunk(obs)[:, :n]), torch.tanh(default(obs)[:, :n])
    assert u_shrunk.abs().max() < 0.02 < u_default.abs().max()  # the default init acts away from the prior
    a = action_prior.to_physical(u_shrunk.numpy(), spec.minimum, spec.maximum, prior)
    assert np.abs(a - prior).max() < 0.02 * (spec.maximum - spec.minimum).max()
    with pytest.raises(ValueError, match="actor_init_scale"):
        LearnerConfig(actor_init_scale=0.0)
    narrow = learners.make_learner(LearnerConfig(algo=algo, actor_init_scale=0.01, actor_init_std=0.1), env)
    with torch.no_grad():
        scale = narrow.actor.module[0](obs)[1]  # (loc, scale) of the TanhNormal
    np.testing.assert_allclose(scale.numpy(), 0.1, rtol=0.05)
    with pytest.raises(ValueError, match="actor_init_std"):
        LearnerConfig(actor_init_std=0.1)


@pytest.mark.parametrize("algo", ["sac", "crossq"])
def test_actor_warmup_updates_train_the_critics_alone_first(algo):
    from laelaps_dmc.learning import agent as agent_lib, learners
    from laelaps_dmc.config import LearnerConfig
    env = torchrl_env.make_env("trot_energy", 0)
    learner = learners.make_learner(LearnerConfig(algo=algo, actor_warmup_updates=4, batch_size=16), env)
    buffer = agent_lib.make_replay_buffer(64, 16)
    buffer.extend(env.rollout(16, break_when_any_done=False).reshape(-1).select(*agent_lib.REPLAY_KEYS))
    actor0 = [p.detach().clone() for p in learner.actor.parameters()]
    critic0 = [p.detach().clone() for p in learner.loss.qvalue_network_params.values(True, True)]
    for _ in range(4):
        learner.update(buffer.sample())
    assert all(torch.equal(a, b) for a, b in zip(actor0, learner.actor.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, learner.loss.qvalue_network_params.values(True, True)))
    for _ in range(3):  # CrossQ's actor steps every policy_delay (3) updates
        learner.update(buffer.sample())
    assert not all(torch.equal(a, b) for a, b in zip(actor0, learner.actor.parameters()))


def test_actor_lr_slows_the_actor_alone():
    """Adam's first step moves each parameter by about its learning rate: with actor_lr 1e-5 the actor moves ~30 times
    less than the critics at lr 3e-4; a bad actor_lr is refused with its value."""
    from laelaps_dmc.learning import agent as agent_lib, learners
    from laelaps_dmc.config import LearnerConfig
    env = torchrl_env.make_env("trot_energy", 0)
    learner = learners.make_learner(LearnerConfig(actor_lr=1e-5, batch_size=16), env)
    buffer = agent_lib.make_replay_buffer(64, 16)
    buffer.extend(env.rollout(16, break_when_any_done=False).reshape(-1).select(*agent_lib.REPLAY_KEYS))
    actor0 = [p.detach().clone() for p in learner.actor.parameters()]
    critic0 = [p.detach().clone() for p in learner.loss.qvalue_network_params.values(True, True)]
    learner.update(buffer.sample())
    actor_step = max(float((a - b).abs().max()) for a, b in zip(actor0, learner.actor.parameters()))
    critic_step = max(float((a - b).abs().max())
                      for a, b in zip(critic0, learner.loss.qvalue_network_params.values(True, True)))
    assert 0 < actor_step <= 1.01e-5 and critic_step == pytest.approx(3e-4, rel=0.01)
    with pytest.raises(ValueError, match="actor_lr=-0.001"):
        LearnerConfig(actor_lr=-1e-3)


def test_the_sample_efficient_preset_is_the_benchmarked_configuration():
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))
    import sample_efficiency
    from absl import flags
    from laelaps_dmc import train

    def config(*argv):
        fv = flags.FlagValues()
        train.define_flags(fv)
        fv(["train", *argv])
        return train.config_from_flags(fv)[0]

    preset = config("--preset", "sample_efficient")
    assert preset.learner == config(*sample_efficiency.CONFIGS["sac_prior_held"]).learner
    assert preset.learner.action_prior == "tuned" and preset.learner.actor_warmup_updates > 0
    assert config("--preset", "sample_efficient", "--alpha_init", "0.5").learner.alpha_init == 0.5  # flags win
    # --preset paper is the paper's SAC, the dataclasses' defaults; no --preset is the default preset.
    from laelaps_dmc.config import DEFAULT_PRESET, PRESETS, LearnerConfig, RunConfig
    paper = config("--preset", "paper")
    assert paper.learner == LearnerConfig() and paper.total_steps == RunConfig().total_steps
    default = config()
    assert default.preset == DEFAULT_PRESET and default.learner == preset.learner  # sample_efficient's learner
    assert (default.total_steps, default.keep_best) == (PRESETS[DEFAULT_PRESET]["total_steps"], "cost_of_transport")
    assert config("--total_steps", "500").total_steps == 500  # flags win over the default preset too


def test_the_from_scratch_preset_is_the_race_configuration_that_earned_it():
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))
    import argparse
    import sample_efficiency
    from absl import flags
    from laelaps_dmc import config as config_lib, train

    def config(*argv):
        fv = flags.FlagValues()
        train.define_flags(fv)
        fv(["train", *argv])
        return train.config_from_flags(fv)[0]

    # The race's one-hour command of sac_same_cot (seed 0) against --preset from_scratch: every setting that defines
    # what is learned, when it stops and which actor is kept is the same.
    args = argparse.Namespace(logdir="/tmp/race", minutes=60, eval_minutes=5)
    race = config(*sample_efficiency.command("sac_same_cot", 0, args)[3:])
    preset = config("--preset", "from_scratch", "--seed", "0", "--logdir", "/tmp/race/sac_same_cot_seed0")
    fields = config_lib.IDENTITY_FIELDS + ("total_steps", "max_train_seconds", "eval_every", "eval_every_seconds",
                                           "eval_episodes", "keep_best")
    assert config_lib.differences(race, preset, fields) == []
    assert preset.task == "trot_cot" and preset.learner.action_prior == "box" and preset.learner.prior_weight == 0
    assert config("--preset", "from_scratch", "--task", "trot_energy").task == "trot_energy"  # the comparison's runs



def test_a_presets_task_arguments_merge_with_the_flags(monkeypatch):
    from absl import flags
    from laelaps_dmc import train
    from laelaps_dmc.config import PRESETS
    # A preset name the flag accepts (the enum is built at import), given task arguments for the test.
    monkeypatch.setitem(PRESETS, "paper", {"task_kwargs": {"leg_groups": "same", "time_limit": 10.0}})

    def config(*argv):
        fv = flags.FlagValues()
        train.define_flags(fv)
        fv(["train", "--preset", "paper", *argv])
        return train.config_from_flags(fv)[0]

    assert config().task_kwargs == {"leg_groups": "same", "time_limit": 10.0}
    assert config("--task_kwargs", '{"time_limit": 5.0, "w_en": 0.1}').task_kwargs == {
        "leg_groups": "same", "time_limit": 5.0, "w_en": 0.1}


@pytest.mark.parametrize("algo", ["sac", "crossq"])
def test_prior_weight_pulls_the_deterministic_action_toward_the_prior(algo):
    from laelaps_dmc.learning import agent as agent_lib, learners
    from laelaps_dmc.config import LearnerConfig
    env = torchrl_env.make_env("trot_energy", 0)
    buffer = agent_lib.make_replay_buffer(64, 32)
    buffer.extend(env.rollout(32, break_when_any_done=False).reshape(-1).select(*agent_lib.REPLAY_KEYS))
    obs = buffer.sample()[torchrl_env.OBSERVATION_KEY]
    n = env.action_spec.shape[-1]

    def distance_after_training(prior_weight):
        torch.manual_seed(0)
        learner = learners.make_learner(LearnerConfig(algo=algo, prior_weight=prior_weight, lr=3e-3,
                                                      batch_size=32), env)
        with torch.no_grad():
            start = torch.tanh(learner.actor_mlp()(obs)[:, :n]).pow(2).mean().item()
        logs = [learner.update(buffer.sample()) for _ in range(30)]
        with torch.no_grad():
            end = torch.tanh(learner.actor_mlp()(obs)[:, :n]).pow(2).mean().item()
        return start, end, logs

    start, held, logs = distance_after_training(1000.0)
    assert "loss_prior" in learners.make_learner(LearnerConfig(algo=algo, prior_weight=1.0), env).LOG_KEYS
    assert any("loss_prior" in log and log["loss_prior"] > 0 for log in logs)
    _, free, logs_free = distance_after_training(0.0)
    assert not any("loss_prior" in log for log in logs_free)
    assert held < 0.25 * start and held < 0.25 * free  # without the term the actor moves off the prior
    with pytest.raises(ValueError, match="prior_weight"):
        LearnerConfig(prior_weight=-1.0)


def test_a_residual_box_bounds_the_learner_around_its_prior_and_the_policy_file_keeps_it(tmp_path):
    spec = suite.load("laelaps", "trot_energy").action_spec()
    low, high = spec.minimum, spec.maximum
    prior = action_prior.resolve("tuned", low, high)
    lower, upper = action_prior.residual_box(prior, low, high, 0.1)
    # prior +- 10 % of each range, cut at the task's bounds (the tuned gait's x0 and a sit next to theirs)
    np.testing.assert_allclose(lower, np.maximum(low, prior - 0.1 * (high - low)))
    np.testing.assert_allclose(upper, np.minimum(high, prior + 0.1 * (high - low)))
    assert np.all(lower >= low) and np.all(upper <= high) and np.all(lower < prior) and np.all(prior < upper)
    assert np.any(upper - lower < 0.2 * (high - low) - 1e-12)  # cut on at least one side somewhere
    np.testing.assert_array_equal(action_prior.residual_box(prior, low, high, 1.0), (low, high))
    with pytest.raises(ValueError, match="fraction 0"):
        action_prior.residual_box(prior, low, high, 0)
    # The agent's -1, 0, +1 land on the box's lower edge, the prior and its upper edge, in the env the task sees.
    env = torchrl_env.make_env("trot_energy", 0, action_prior=prior.tolist(), action_bounds=(lower, upper))
    got_low, got_high = torchrl_env.agent_action_bounds(env)
    np.testing.assert_array_equal(got_low, lower)
    np.testing.assert_array_equal(got_high, upper)
    env.reset()
    for u, expected in ((-1.0, lower), (0.0, prior), (1.0, upper)):
        td = env.reset()
        td["action"] = torch.full((12,), u)
        env.step(td)
        np.testing.assert_allclose(env.base_env.composer_env.task.last_action, expected, atol=1e-6)
    # The agent sees [-1, 1], and the learner's untrained deterministic actor acts at the prior.
    agent_spec = env.action_spec_unbatched
    np.testing.assert_array_equal(agent_spec.space.low.numpy(), -1.0)
    np.testing.assert_array_equal(agent_spec.space.high.numpy(), 1.0)
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from laelaps_dmc.config import LearnerConfig
    from laelaps_dmc.learning import learners
    learner = learners.make_learner(LearnerConfig(action_prior="tuned", actor_init_scale=0.01, prior_box=0.1), env)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        env.step(learner.policy(env.reset()))
    acted = env.base_env.composer_env.task.last_action
    assert np.all(np.abs(acted - prior) <= 0.02 * (upper - lower))
    with pytest.raises(ValueError, match="within the task's"):
        torchrl_env.make_env("trot_energy", 0, action_prior=prior.tolist(), action_bounds=(low - 0.01, upper))
    with pytest.raises(ValueError, match="need an action prior"):
        torchrl_env.make_env("trot_energy", 0, action_bounds=(lower, upper))
    # A training run with --prior_box writes a policy that acts only inside its box, on the plain task too.
    logdir = str(tmp_path / "residual")
    proc = _run("--total_steps", "30", "--logdir", logdir, "--action_prior", "tuned", "--prior_box", "0.1", *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    policy = load_policy(os.path.join(logdir, "policy.pt"))
    np.testing.assert_allclose(policy.action_low, lower)
    np.testing.assert_allclose(policy.action_high, upper)
    plain = suite.load("laelaps", "trot_energy", task_kwargs={"random": 3})
    action = policy(plain.reset().observation)
    assert np.all(action >= lower) and np.all(action <= upper)
    bad = _run("--total_steps", "30", "--logdir", str(tmp_path / "bad"), "--prior_box", "0.1", *TINY)
    assert bad.returncode != 0 and "prior_box=0.1" in bad.stderr and "Traceback" not in bad.stderr


def test_a_run_with_the_symmetric_map_writes_it_into_its_policy_and_refuses_it_without_a_prior(tmp_path):
    logdir = str(tmp_path / "symmetric")
    proc = _run("--total_steps", "30", "--logdir", logdir, "--action_prior", "tuned", "--prior_map", "symmetric",
                *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    policy = load_policy(os.path.join(logdir, "policy.pt"))
    assert policy.action_prior_map == "symmetric"
    assert json.load(open(os.path.join(logdir, "config.json")))["learner"]["prior_map"] == "symmetric"
    for flags_, message in ((("--prior_map", "symmetric"), "prior_map='symmetric' maps the agent's action"),
                            (("--action_prior", "tuned", "--prior_map", "symmetric", "--backend", "mjx"),
                             "--prior_map=symmetric is not supported by --backend mjx")):
        bad = _run("--total_steps", "30", "--logdir", str(tmp_path / "bad"), *flags_, *TINY)
        assert bad.returncode != 0 and message in bad.stderr and "Traceback" not in bad.stderr, bad.stderr[-2000:]
