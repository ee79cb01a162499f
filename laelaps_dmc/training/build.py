"""A RunConfig -> the objects of a run: the eval env, learner, replay buffer, log and `Run` (fresh or resumed, with
config.json written), and the collector of the training envs (MuJoCo workers, or MJX for --backend mjx).
"""

from __future__ import annotations

import os
import time
from typing import Any, Dict, Optional

from laelaps_dmc import cli, suite
from laelaps_dmc.config import RunConfig
from laelaps_dmc.learning import checkpoints
from laelaps_dmc.training.logdir import CHECKPOINT_FILE, CONFIG_FILE, REPLAY_DIR, provenance
from laelaps_dmc.training.run import Run


def env_arguments(cfg: RunConfig, training: bool = False, terrain_level: Optional[float] = None,
                  step: Optional[int] = None) -> Dict[str, Any]:
    """`torchrl_env.make_env` keyword arguments of the run: task and environment kwargs, the action prior [m] and,
    with --prior_box, the agent's narrowed action box ([lower, upper], physical units).

    training: those of the training environments, at --train_physics_timestep when it is set (the evaluation
    environment always runs at the task's own step); `step` as in `training_task_kwargs`."""
    from laelaps_dmc.learning import action_prior
    task_kwargs = training_task_kwargs(cfg, terrain_level, step) if training else evaluation_task_kwargs(cfg)
    try:
        task = suite.build_task(cfg.task, **task_kwargs)
    except (TypeError, ValueError) as e:
        flag = (f"--train_physics_timestep={cfg.train_physics_timestep}" if training and cfg.train_physics_timestep
                else f"--task_kwargs={cfg.task_kwargs}")
        raise cli.FlagError(f"cannot build task {cfg.task!r} with {flag}: {e}") from None
    spec = task.action_spec(None)
    try:
        prior = action_prior.resolve(cfg.learner.action_prior, spec.minimum, spec.maximum, task.nominal_action)
    except (ValueError, FileNotFoundError) as e:
        raise cli.FlagError(f"--action_prior={cfg.learner.action_prior!r}: {e}") from None
    if cfg.learner.prior_map != action_prior.PIECEWISE and cfg.backend == "mjx":
        raise cli.FlagError(f"--prior_map={cfg.learner.prior_map} is not supported by --backend mjx (its env maps "
                            "the action piecewise); use --backend mujoco or --prior_map piecewise")
    bounds = None
    if cfg.learner.prior_box:  # a residual learner: the agent's box is a neighbourhood of the prior
        if cfg.backend == "mjx":
            raise cli.FlagError(f"--prior_box={cfg.learner.prior_box} is not supported by --backend mjx (its env "
                                "acts on the whole box); use --backend mujoco or --prior_box 0")
        bounds = [b.tolist() for b in action_prior.residual_box(prior, spec.minimum, spec.maximum,
                                                                 cfg.learner.prior_box)]
    if cfg.treadmill_share:
        try:
            suite.treadmill_companion(cfg.task, task_kwargs)
        except ValueError as e:
            raise cli.FlagError(f"--treadmill_share={cfg.treadmill_share}: {e}") from None
    return {"task_kwargs": task_kwargs, "environment_kwargs": cfg.environment_kwargs,
            "action_prior": None if prior is None else prior.tolist(), "action_bounds": bounds,
            "treadmill_share": float(cfg.treadmill_share), "prior_map": cfg.learner.prior_map}


def training_task_kwargs(cfg: RunConfig, terrain_level: Optional[float] = None,
                         step: Optional[int] = None) -> Dict[str, Any]:
    """The task kwargs of the training environments: the run's, with --train_physics_timestep [s] and
    --torque_limit_termination when set (at agent step `step`, once it is at --torque_limit_termination_start;
    None: as the run ends, i.e. on whenever it is set), and on the terrain curriculum the level a resumed run had
    reached (`terrain_level`)."""
    kwargs = dict(cfg.task_kwargs)
    if cat_active(cfg, step):
        kwargs["torque_limit_termination"] = float(cfg.torque_limit_termination)
    if cfg.train_physics_timestep:
        kwargs["physics_timestep"] = float(cfg.train_physics_timestep)
    if terrain_level is not None and cfg.task in suite.CURRICULUM_TASKS:
        kwargs["terrain_start_level"] = float(terrain_level)
    return kwargs


def cat_active(cfg: RunConfig, step: Optional[int]) -> bool:
    """Whether --torque_limit_termination acts on the training environments at agent step `step` (None: at the end
    of the run)."""
    return bool(cfg.torque_limit_termination) and (step is None or step >= cfg.torque_limit_termination_start)


#: What the evaluations of a curriculum task (`suite.CURRICULUM_TASKS`) hold fixed: every condition at the hardest
#: level (step 0: the evaluation episodes do not move the level, so evaluations compare).
TERRAIN_EVALUATION = {"terrain_start_level": 1.0, "terrain_step": 0.0}


def evaluation_task_kwargs(cfg: RunConfig) -> Dict[str, Any]:
    """The task kwargs of the evaluation environment: the run's (at the task's own physics step); on the terrain
    curriculum at `TERRAIN_EVALUATION`, whatever level and step the training environments use."""
    kwargs = dict(cfg.task_kwargs)
    if cfg.task in suite.CURRICULUM_TASKS:
        kwargs.update(TERRAIN_EVALUATION)
    return kwargs


def build_run(cfg: RunConfig, ckpt, saved_json, without_replay: bool = False) -> Run:
    """The eval env, learner, replay buffer, log and `Run` of a (fresh or resumed) run; `without_replay`: resumed
    with an empty replay buffer (`Run.restore`)."""
    from laelaps_dmc.learning import agent as agent_lib, learners, run_log, torchrl_env
    env_kwargs = env_arguments(cfg)
    env_arguments(cfg, training=True)  # a bad --train_physics_timestep fails here, before anything is written
    try:
        eval_env = torchrl_env.make_env(cfg.task, cfg.seed + 10_000, **env_kwargs)
    except (TypeError, ValueError) as e:
        raise cli.FlagError(f"cannot build task {cfg.task!r} with {env_kwargs}: {e}") from None
    low, high = torchrl_env.agent_action_bounds(eval_env)  # what the agent's [-1, 1] spans
    env_info = {"obs_dim": torchrl_env.flat_observation_dim(eval_env),
                "action_dim": int(eval_env.action_spec_unbatched.shape[-1]),
                "observation_keys": list(torchrl_env.observation_keys(eval_env.base_env.composer_env)),
                "action_low": low.tolist(), "action_high": high.tolist(), "action_prior": env_kwargs["action_prior"],
                "action_prior_map": env_kwargs["prior_map"]}
    if ckpt is not None:
        checkpoints.check_checkpoint(ckpt, os.path.join(cfg.logdir, CHECKPOINT_FILE), task=cfg.task,
                                     obs_dim=env_info["obs_dim"],
                                     action_dim=env_info["action_dim"])
    learner = learners.make_learner(cfg.learner, eval_env, cfg.device)
    replay = agent_lib.make_replay_buffer(cfg.learner.buffer_size, cfg.learner.batch_size,
                                          scratch_dir=os.path.join(cfg.logdir, REPLAY_DIR),
                                          existing=ckpt is not None and not without_replay)
    config_json = provenance(cfg, saved_json, learner, env_info)
    resume_step = int(ckpt["counters"]["step"]) if ckpt is not None else None
    os.makedirs(cfg.logdir, exist_ok=True)
    log = run_log.MetricsLog(cfg.logdir, run_log.csv_columns(learner.LOG_KEYS), resume_step=resume_step)
    run = Run(cfg, learner, replay, eval_env, env_info, config_json, log)
    if ckpt is not None:
        run.restore(ckpt, without_replay=without_replay)
        config_json["resumes"].append({"step": resume_step, "time": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                   time.gmtime()),
                                       "git": config_json["git"]})
        run._log("resume", buffer_size=len(replay))
        print(f"resumed {cfg.logdir} at step {resume_step} ({run.counters['updates']} updates, replay buffer "
              f"{len(replay)} rows)", flush=True)
        if without_replay:
            print(f"without its replay buffer: the restored policy refills {run.counters['refill_rows']} rows "
                  "before the updates go on", flush=True)
    checkpoints.write_json(run.path(CONFIG_FILE), config_json)
    return run


def make_collector(run: Run):
    """The collector of the training envs, acting with the run's policy from its current step on."""
    from laelaps_dmc.learning import agent as agent_lib
    cfg, counters = run.cfg, run.counters
    env_kwargs = env_arguments(cfg, training=True, terrain_level=run.stats.get("terrain_level"),
                               step=counters["step"])
    # Seeds of the collector envs differ per resume so a resumed run does not replay the same episodes, and so do
    # those of a collector rebuilt when --torque_limit_termination starts acting.
    seed = cfg.seed + 1000 * counters["resumes"] + 500 * int(cat_active(cfg, counters["step"]) and
                                                            cfg.torque_limit_termination_start > 0)
    random_frames = max(0, cfg.learner.learning_starts - counters["step"])
    if cfg.backend == "mjx":
        try:
            from laelaps_dmc.mjx.torchrl_env import make_mjx_collector
            return make_mjx_collector(
                cfg.task, run.learner.policy, num_envs=cfg.num_envs, frames_per_batch=cfg.frames_per_batch,
                init_random_frames=random_frames, seed=seed, device=cfg.device, task_kwargs=cfg.task_kwargs,
                environment_kwargs=cfg.environment_kwargs, action_prior=env_kwargs["action_prior"])
        except (ImportError, ValueError) as e:
            raise cli.FlagError(f"--backend mjx: {e}") from None
    return agent_lib.make_collector(
        agent_lib.env_factory(cfg.task, None, **env_kwargs), run.learner.policy, num_workers=cfg.num_workers,
        frames_per_batch=cfg.frames_per_batch, init_random_frames=random_frames, total_frames=-1, seed=seed,
        device=cfg.device, asynchronous=cfg.async_collection)
