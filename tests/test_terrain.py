"""The terrain curriculum (`terrain_trot_energy`): the incline and bumps of its heightfield, the conditions a level
draws, the level's moves, their reproducibility from a seed, and a training run that resumes at its level."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from laelaps_dmc import config as config_lib, suite
from laelaps_dmc.env.terrain import KINDS, TerrainCurriculum


def _load(**kwargs):
    return suite.load("laelaps", "terrain_trot_energy", task_kwargs={"random": 5, **kwargs})


def _run_episode(env):
    ts = env.reset()
    while not ts.last():
        ts = env.step(env.task.nominal_action)
    return dict(env.task.metrics)


def test_level_zero_is_level_ground_without_pushes_or_randomisation():
    env = _load(terrain_start_level=0.0, terrain_step=0.0)
    for _ in range(3):
        env.reset()
        c = env.task.condition
        assert (c.slope, c.amplitude, c.push, c.randomization.enabled) == (0.0, 0.0, 0.0, False)
        assert np.all(env.task.arena.heights == 0.0)
        assert env.task.arena.inclination == 0.0


def test_an_incline_episode_is_a_plane_through_the_spawn_point_and_the_robot_starts_on_it():
    env = _load(terrain_start_level=1.0, terrain_step=0.0)
    for _ in range(20):
        env.reset()
        if env.task.condition.kind == "slope" and abs(env.task.condition.slope) > 2.0:
            break
    theta = np.deg2rad(env.task.condition.slope)
    arena = env.task.arena
    assert abs(env.task.condition.slope) <= 8.0
    for x in (-0.5, 1.0, 3.0, 6.0):
        assert arena.ground_height(x, 0.3) == pytest.approx(x * np.tan(theta), abs=1e-9)
    # The robot starts standing on the incline: toes in contact, and still up after the first agent step.
    env.physics.forward()
    assert env.physics.data.ncon > 0
    env.step(env.task.nominal_action)
    assert not env.task.metrics["fallen"]


def test_a_level_draws_each_kind_within_its_share_of_the_hardest_condition():
    curriculum = TerrainCurriculum()
    rng = np.random.RandomState(0)
    draws = [curriculum.condition(0.5, rng) for _ in range(300)]
    assert {d.kind for d in draws} == set(KINDS)
    assert max(abs(d.slope) for d in draws) <= 4.0 and max(abs(d.slope) for d in draws) > 3.5
    assert max(d.amplitude for d in draws) <= 0.03 and max(d.push for d in draws) <= 5.0
    # One kind per episode; randomisation on every episode at half the documented fractions.
    for d in draws:
        assert sum(v != 0.0 for v in (d.slope, d.amplitude, d.push)) <= 1
        assert d.randomization.friction == pytest.approx(0.15) and d.randomization.gains == pytest.approx(0.1)


def test_min_share_draws_only_the_upper_sizes_of_a_level_both_ways_and_zero_keeps_the_old_draws():
    rng = np.random.RandomState(3)
    draws = [TerrainCurriculum(min_share=0.75).condition(1.0, rng) for _ in range(400)]
    slopes = [d.slope for d in draws if d.kind == "slope"]
    bumps = [d.amplitude for d in draws if d.kind == "rough"]
    assert min(abs(x) for x in slopes) >= 6.0 - 1e-9 and max(abs(x) for x in slopes) <= 8.0
    assert min(slopes) < -7.0 and max(slopes) > 7.0  # downhill and uphill both
    assert min(bumps) >= 0.045 - 1e-12 and max(bumps) <= 0.06
    # min_share 0 (the default) is the uniform draw of earlier runs, condition for condition, so a run started
    # before the option resumes on the episodes it would have had.
    a, b = np.random.RandomState(4), np.random.RandomState(4)
    for _ in range(50):
        x = TerrainCurriculum().condition(0.7, a)
        kind, u = KINDS[int(b.randint(len(KINDS)))], float(b.uniform())
        assert x.kind == kind
        assert x.slope == pytest.approx(0.7 * 8.0 * (2 * u - 1) if kind == "slope" else 0.0, abs=1e-12)
        assert x.amplitude == pytest.approx(0.7 * 0.06 * u if kind == "rough" else 0.0, abs=1e-12)
    with pytest.raises(ValueError, match="min_share=1.5"):
        _load(terrain_min_share=1.5)


def test_the_level_moves_up_with_a_goal_and_down_without_one():
    c = TerrainCurriculum(step=0.1)
    assert c.next_level(0.5, True) == pytest.approx(0.6) and c.next_level(0.5, False) == pytest.approx(0.4)
    assert c.next_level(1.0, True) == 1.0 and c.next_level(0.0, False) == 0.0
    env = _load(terrain_start_level=0.0, terrain_step=0.1, time_limit=30.0)
    first = _run_episode(env)  # level ground: the nominal gait reaches the goal
    assert first["terrain_level"] == 0.0 and first["success"] == 1.0
    assert _run_episode(env)["terrain_level"] == pytest.approx(0.1)
    short = _load(terrain_start_level=0.5, terrain_step=0.1, time_limit=2.0)  # no goal within 2 s
    assert _run_episode(short)["terrain_level"] == 0.5 and _run_episode(short)["terrain_level"] == pytest.approx(0.4)


def test_a_seed_and_a_start_level_repeat_the_conditions():
    def conditions(seed):
        env = suite.load("laelaps", "terrain_trot_energy",
                         task_kwargs={"random": seed, "terrain_start_level": 0.8, "terrain_step": 0.0})
        out = []
        for _ in range(4):
            env.reset()
            out.append((env.task.condition, env.task.arena.heights.sum(), env.task.randomization_draw.friction))
        return out
    a, b, c = conditions(11), conditions(11), conditions(12)
    assert [x[0] for x in a] == [x[0] for x in b] and [x[1:] for x in a] == [x[1:] for x in b]
    assert [x[0] for x in a] != [x[0] for x in c]


def test_curriculum_arguments_are_checked_and_belong_to_the_terrain_task():
    with pytest.raises(ValueError, match="start_level=1.5"):
        _load(terrain_start_level=1.5)
    with pytest.raises(ValueError, match="terrain_step.*terrain_trot_energy"):
        suite.load("laelaps", "trot_energy", task_kwargs={"terrain_step": 0.1})


def test_a_training_run_resumes_at_the_level_it_reached(tmp_path):
    from laelaps_dmc.training import build
    logdir = str(tmp_path / "run")
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONWARNINGS="ignore::DeprecationWarning")
    # Half its episodes on the treadmill (no level: they leave it where the terrain episodes put it).
    cmd = [sys.executable, "-m", "laelaps_dmc.train", "--task", "terrain_trot_energy", "--logdir", logdir,
           "--task_kwargs", json.dumps({"time_limit": 3.0, "terrain_start_level": 0.5, "terrain_step": 0.1}),
           "--learning_starts", "50", "--buffer_size", "1000", "--eval_episodes", "1", "--eval_every", "0",
           "--checkpoint_every", "1000", "--progress=false", "--total_steps", "40", "--preset", "paper",
           "--treadmill_share", "0.5"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = torch.load(os.path.join(logdir, "checkpoint.pt"), weights_only=True)
    level = ckpt["stats"]["terrain_level"]
    # 3 s episodes cannot reach the 4 m goal: every episode moved the level down from 0.5.
    assert 0.0 <= level < 0.5
    cfg = config_lib.RunConfig.from_dict(json.load(open(os.path.join(logdir, "config.json"))))
    assert cfg.treadmill_share == 0.5
    resumed = build.env_arguments(cfg, training=True, terrain_level=level)["task_kwargs"]
    assert resumed["terrain_start_level"] == level and resumed["terrain_step"] == 0.1
    # The evaluation environment holds the hardest level fixed.
    assert build.env_arguments(cfg)["task_kwargs"]["terrain_step"] == 0.0


def test_terrain_trot_cot_is_the_same_curriculum_with_the_cot_priced_reward():
    from laelaps_dmc.training import build
    kw = {"random": 7, "terrain_start_level": 0.9, "terrain_step": 0.0}
    a = suite.load("laelaps", "terrain_trot_energy", task_kwargs=kw)
    b = suite.load("laelaps", "terrain_trot_cot", task_kwargs=kw)
    for _ in range(3):
        a.reset(), b.reset()
        assert a.task.condition == b.task.condition
    ta, tb = a.step(a.task.nominal_action), b.step(b.task.nominal_action)
    assert a.task.metrics["distance"] == b.task.metrics["distance"]  # the same physics
    assert ta.reward != tb.reward and b.task.config.reward == "energy_cot"
    # Its runs resume at their level and evaluate at the top, as terrain_trot_energy's do.
    cfg = config_lib.RunConfig(task="terrain_trot_cot", logdir="/tmp/x")
    assert build.evaluation_task_kwargs(cfg) == build.TERRAIN_EVALUATION
    assert build.training_task_kwargs(cfg, terrain_level=0.4) == {"terrain_start_level": 0.4}


def test_treadmill_episodes_mix_into_the_curriculum_reproducibly_with_the_same_specs():
    from laelaps_dmc.learning import torchrl_env
    kw = {"privileged_state": True, "time_limit": 1.0, "terrain_min_share": 0.5}
    env = torchrl_env.make_env("terrain_trot_cot", 3, task_kwargs=kw, treadmill_share=0.3)
    mixture = env.base_env

    def episodes(seed, n=12):
        env.set_seed(seed)
        out = []
        for _ in range(n):
            td = env.rand_step(env.reset())
            arena = type(mixture.composer_env.task.arena).__name__
            level = float(td["next", "metrics", "terrain_level"])
            out.append((mixture.current, arena, None if np.isnan(level) else level))
        return out
    a = episodes(5)
    assert a == episodes(5) and a != episodes(6)
    assert {x[:2] for x in a} == {(0, "Terrain"), (1, "Treadmill")}
    assert all((level is None) == (i == 1) for i, _, level in a)  # a treadmill episode has no level
    belt = mixture.envs[1].composer_env.task
    assert belt.config.reward == "energy_cot" and belt.config.privileged_state  # the task's reward and arguments
    assert env.observation_spec["observation"].shape == (90,)
    with pytest.raises(ValueError, match="curriculum tasks"):
        torchrl_env.make_env("trot_energy", 0, treadmill_share=0.3)
    with pytest.raises(ValueError, match="treadmill_share"):
        config_lib.RunConfig(task="terrain_trot_cot", treadmill_share=1.0)
