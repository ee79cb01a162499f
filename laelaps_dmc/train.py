r"""Trains a learner (SAC by default, the paper's settings) on a Laelaps trotting task: `python -m laelaps_dmc.train`.

    python -m laelaps_dmc.train                                    # trot_energy, SAC, the paper's settings
    python -m laelaps_dmc.train --task trot --seed 1 --logdir runs/trot_s1
    python -m laelaps_dmc.train --logdir runs/trot_s1 --resume     # continue a killed run

Every flag is a field of `laelaps_dmc.config.RunConfig` or `LearnerConfig`, with the field's docstring as its help.
--resume warns in one line when config.json's mujoco / dm-control versions are not the installed ones.

Outputs under --logdir:
  config.json     the RunConfig (config_version 2), library versions, git commit, the resumes
  metrics.csv     one row per episode, per update block, per evaluation and per resume (`laelaps_dmc.learning.run_log`)
  events.*        TensorBoard scalars, only when `tensorboard` is installed
  checkpoint.pt   the learner's state, counters, RNG states and the replay buffer's state (`laelaps_dmc.learning.checkpoints`),
                  written atomically
  policy.pt       the actor alone, for `laelaps_dmc.load_policy`, with the mujoco / dm-control versions it ran with
  best_policy.pt  the actor of the best evaluation so far by --keep_best (same format, plus its "evaluation")
  replay_buffer/  the memory-mapped replay storage

Defaults, their sources and the checkpoint format: BUILD_NOTES.md, "Training".
"""

from __future__ import annotations

import dataclasses
import math
import os
import random
import signal
import subprocess
import sys
import time
from typing import Any, Dict, Optional, Sequence

import numpy as np
import torch
from absl import flags

from laelaps_dmc.learning import checkpoints
from laelaps_dmc import cli, config as config_lib, suite, versions as versions_lib
from laelaps_dmc.learning.checkpoints import CheckpointError
from laelaps_dmc.config import LearnerConfig, RunConfig

TASKS = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
CONFIG_FILE, CHECKPOINT_FILE, POLICY_FILE, REPLAY_DIR = "config.json", "checkpoint.pt", "policy.pt", "replay_buffer"
BEST_POLICY_FILE = "best_policy.pt"
#: Kept for callers of the earlier API: the checkpoint helpers live in `laelaps_dmc.learning.checkpoints`.
TrainError = CheckpointError
load_checkpoint, check_checkpoint = checkpoints.load_checkpoint, checkpoints.check_checkpoint

# ====================================================================================================================
# Flags: one per RunConfig / LearnerConfig field, help from the field's docstring
# ====================================================================================================================

_LOWER_BOUNDS = {"total_steps": 1, "num_workers": 1, "frames_per_batch": 1, "eval_every": 0, "eval_episodes": 1,
                 "checkpoint_every": 1, "torch_threads": 0, "buffer_size": 1, "batch_size": 1, "learning_starts": 0,
                 "lr": 0.0, "utd_ratio": 0.0, "alpha_init": 0.0, "eval_every_seconds": 0.0,
                 "max_train_seconds": 0.0, "num_envs": 1}
_ENUMS = {"task": TASKS, "activation": ("relu", "tanh", "elu"), "preset": ("",) + tuple(config_lib.PRESETS),
          "backend": config_lib.BACKENDS, "keep_best": config_lib.KEEP_BEST}
_JSON_FIELDS = ("task_kwargs", "environment_kwargs")


def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    from laelaps_dmc.learning.learners import LEARNERS
    _ENUMS["algo"] = tuple(LEARNERS)
    docs = {**config_lib.field_docs(RunConfig), **config_lib.field_docs(LearnerConfig)}
    defaults = config_lib.flat_fields(RunConfig())
    for name in config_lib.RUN_FIELDS + config_lib.LEARNER_FIELDS:
        default, doc = defaults[name], docs[name]
        if name in _ENUMS:
            flags.DEFINE_enum(name, default, list(_ENUMS[name]), doc, flag_values=fv)
        elif name in _JSON_FIELDS:
            flags.DEFINE_string(name, "{}", doc + " A JSON object, e.g. '{\"time_limit\": 5.0}'.", flag_values=fv)
        elif name == "logdir":
            flags.DEFINE_string(name, None, doc, flag_values=fv)
        elif name == "target_entropy":
            flags.DEFINE_float(name, None, doc, flag_values=fv)
        elif name in ("hidden_sizes", "critic_hidden_sizes"):
            flags.DEFINE_list(name, [str(h) for h in default], doc, flag_values=fv)
        elif isinstance(default, bool):
            flags.DEFINE_bool(name, default, doc, flag_values=fv)
        elif isinstance(default, int):
            flags.DEFINE_integer(name, default, doc, lower_bound=_LOWER_BOUNDS.get(name), flag_values=fv)
        elif isinstance(default, float):
            flags.DEFINE_float(name, default, doc, lower_bound=_LOWER_BOUNDS.get(name), flag_values=fv)
        else:
            flags.DEFINE_string(name, default, doc, flag_values=fv)
    flags.DEFINE_bool("resume", False, "Continue the run in --logdir from its checkpoint.pt; fails if there is none.",
                      flag_values=fv)



def config_from_flags(fv: flags.FlagValues = flags.FLAGS):
    """(RunConfig, explicitly given field names) from the parsed flags."""
    values: Dict[str, Any] = {name: fv[name].value for name in config_lib.RUN_FIELDS + config_lib.LEARNER_FIELDS}
    values["hidden_sizes"] = cli.int_list("hidden_sizes", fv.hidden_sizes)
    values["critic_hidden_sizes"] = cli.int_list("critic_hidden_sizes", fv.critic_hidden_sizes) \
        if fv.critic_hidden_sizes else ()
    for name in _JSON_FIELDS:
        values[name] = cli.json_dict(name, fv[name].value)
    values["logdir"] = fv.logdir or ""
    explicit = {name for name in values if fv[name].present}
    # Explicit flags win over the preset, the preset over the algorithm's own defaults, those over the dataclass's.
    preset = {k: v for k, v in config_lib.PRESETS.get(values["preset"], {}).items() if k not in explicit}
    values.update(preset)
    algo = {k: v for k, v in algorithm_defaults(values["algo"], explicit).items() if k not in preset}
    values.update(algo)
    if "frames_per_batch" not in explicit | set(preset) | set(algo):
        # The default follows --num_workers / --num_envs, so that e.g. --backend mjx --num_envs 4 needs no more flags.
        values["frames_per_batch"] = config_lib.default_frames_per_batch(values["backend"], values["num_workers"],
                                                                         values["num_envs"])
    learner = LearnerConfig(**{k: values.pop(k) for k in config_lib.LEARNER_FIELDS})
    return RunConfig(learner=learner, **values), explicit


def algorithm_defaults(algo: str, explicit) -> Dict[str, Any]:
    """The algorithm's own defaults (`learners.LEARNERS[algo].DEFAULTS`) for the fields not given explicitly."""
    from laelaps_dmc.learning.learners import LEARNERS
    return {k: v for k, v in LEARNERS[algo].DEFAULTS.items() if k not in explicit}


# ====================================================================================================================
# Logdir, resume and provenance
# ====================================================================================================================

def _git_commit():
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                                timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return {"commit": commit or "unknown", "dirty": bool(dirty)}
    except (OSError, subprocess.SubprocessError):
        return {"commit": "unknown", "dirty": None}


def _versions():
    out = {"python": sys.version.split()[0]}
    for name in ("dm-control", "mujoco", "torch", "torchrl", "tensordict", "numpy", "laelaps_dmc"):
        out[name] = versions_lib.installed_version(name)
    return out


def check_logdir(logdir: str) -> None:
    """FlagError unless --logdir is a directory or can become one (no existing file at it or above it)."""
    path = os.path.abspath(logdir)
    while not os.path.exists(path) and os.path.dirname(path) != path:
        path = os.path.dirname(path)
    where = "" if path == os.path.abspath(logdir) else f" ({path} is)"
    cli.check(os.path.isdir(path), "logdir", logdir,
              f"a directory for the run's files, existing or to be created, not a file{where}")


def resolve_logdir(requested: RunConfig, resume: bool, explicit=()):
    """Checks --logdir against --resume. Returns (the run's config, the saved config.json or None).

    On resume the saved configuration wins for every field not given explicitly; an explicitly given identity
    field (task, seed, task/environment kwargs, learner) that differs is an error, field by field.
    """
    logdir = requested.logdir
    check_logdir(logdir)
    config_path, ckpt_path = os.path.join(logdir, CONFIG_FILE), os.path.join(logdir, CHECKPOINT_FILE)
    has_run = any(os.path.exists(os.path.join(logdir, f)) for f in (CONFIG_FILE, CHECKPOINT_FILE, REPLAY_DIR))
    if not resume:
        if has_run:
            saved_task = checkpoints.read_json(config_path).get("task") if os.path.exists(config_path) else None
            if saved_task is not None and saved_task != requested.task:
                raise CheckpointError(f"--logdir {logdir} holds a run of task {saved_task!r}, not "
                                      f"{requested.task!r}; choose another --logdir (or pass --resume to continue "
                                      "that run)")
            raise CheckpointError(f"--logdir {logdir} already holds a run; pass --resume to continue it or choose "
                                  "another --logdir")
        return requested, None
    if not os.path.exists(ckpt_path):
        raise CheckpointError(f"--resume: no checkpoint at {ckpt_path}; nothing to resume (drop --resume to start a "
                              "fresh run in a new --logdir)")
    if not os.path.exists(config_path):
        raise CheckpointError(f"--resume: {config_path} is missing; cannot tell which run {logdir} holds")
    saved_json = checkpoints.read_json(config_path)
    try:
        saved = RunConfig.from_dict(saved_json)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"--resume: {config_path} is not a configuration this laelaps_dmc reads: {e}") from None
    for field, old, new in config_lib.differences(saved, requested, config_lib.IDENTITY_FIELDS):
        if field in explicit:
            raise CheckpointError(f"--resume: {logdir} holds a run with {field}={old!r}, but --{field}={new!r} was "
                                  "given; drop the flag or choose another --logdir")
    # "versions" is what the run last ran with (versions_at_start keeps the first): a change warns once.
    versions_lib.version_mismatch_warning(saved_json.get("versions"), f"the run in {logdir}")
    changes = {k: v for k, v in config_lib.flat_fields(requested).items() if k in explicit and k != "logdir"}
    if "hidden_sizes" in changes:
        changes["hidden_sizes"] = tuple(changes["hidden_sizes"])
    return saved.replace(logdir=logdir, **changes), saved_json


def _provenance(cfg: RunConfig, saved_json, learner, env_info) -> Dict[str, Any]:
    """config.json: the RunConfig plus what the run needs to be reproduced and its policy rebuilt."""
    from laelaps_dmc.learning import torchrl_env
    out = cfg.to_dict()
    out.update(env_info)
    out.update(learner.describe())
    out.update({"logdir": os.path.abspath(cfg.logdir), "versions": _versions(), "git": _git_commit(),
                "agent_action_space": "[-1, 1] (ActionScaling onto action_low..action_high)",
                "replay": "TensorDictReplayBuffer(LazyMemmapStorage), uniform",
                "observation_space": f"flat float32 {torchrl_env.OBSERVATION_KEY!r} in eq. (11) order",
                "resumes": list(saved_json.get("resumes", [])) if saved_json else []})
    if saved_json:
        out["created"] = saved_json.get("created")
        out["versions_at_start"] = saved_json.get("versions_at_start", saved_json.get("versions"))
        out["git_at_start"] = saved_json.get("git_at_start", saved_json.get("git"))
    else:
        out["created"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return out


# ====================================================================================================================
# The run: learner, replay, counters, log, checkpoints
# ====================================================================================================================

class _StopFlag:
    """SIGINT / SIGTERM: finish the current batch, write a checkpoint, exit."""

    def __init__(self):
        self.requested = False
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, frame):
        if self.requested:  # second signal: stop now
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)


class Run:
    """The state a checkpoint holds, and the writing of checkpoint.pt, policy.pt and the log rows."""

    def __init__(self, cfg: RunConfig, learner, replay, eval_env, env_info: Dict[str, Any], config_json, log):
        self.cfg, self.learner, self.rb, self.eval_env, self.env_info = cfg, learner, replay, eval_env, env_info
        self.config_json, self.log = config_json, log
        self.counters = {"step": 0, "updates": 0, "episodes": 0, "batches": 0, "resumes": 0, "train_seconds": 0.0}
        self.stats: Dict[str, Any] = {"last_episode": {}, "last_eval": {}, "last_losses": {}}
        self.undo_window = cfg.checkpoint_every + cfg.frames_per_batch

    def path(self, name):
        return os.path.join(self.cfg.logdir, name)

    def restore(self, ckpt):
        self.learner.load_state_dict(ckpt["learner"])
        self.counters.update({k: (float(v) if k == "train_seconds" else int(v)) for k, v in ckpt["counters"].items()})
        self.stats.update(ckpt.get("stats", {}))
        checkpoints.restore_replay(self.rb, ckpt["replay"], self.path(REPLAY_DIR))
        if len(self.rb) != int(ckpt["replay"]["len"]):
            raise CheckpointError(f"replay buffer restored with {len(self.rb)} rows, the checkpoint says "
                                  f"{ckpt['replay']['len']}")
        checkpoints.set_rng_state(ckpt["rng"])
        self.counters["resumes"] += 1
        # A kill between writing best_policy.pt and the next checkpoint leaves the file ahead of the checkpoint:
        # the file is what the user has, so it is the bar later evaluations must clear.
        on_disk = _best_evaluation(self.path(BEST_POLICY_FILE))
        if on_disk and on_disk.get("criterion") == self.cfg.keep_best and \
                _beats(on_disk["score"], self.cfg.keep_best, self.stats.get("best_eval")):
            self.stats["best_eval"] = on_disk

    def policy_file(self):
        from laelaps_dmc.learning import policy as policy_lib
        info = self.env_info
        return policy_lib.policy_data(
            task_name=self.cfg.task, obs_dim=info["obs_dim"], action_dim=info["action_dim"],
            observation_keys=info["observation_keys"], action_low=info["action_low"],
            action_high=info["action_high"], actor_mlp=self.learner.actor_mlp(),
            hidden_sizes=self.cfg.learner.hidden_sizes, activation=self.cfg.learner.activation,
            step=self.counters["step"], config={k: v for k, v in self.config_json.items() if k != "resumes"},
            prior=info["action_prior"])

    def checkpoint(self):
        data = {"format": checkpoints.CHECKPOINT_FORMAT, "version": checkpoints.CHECKPOINT_VERSION,
                "task": self.cfg.task, "obs_dim": self.env_info["obs_dim"], "action_dim": self.env_info["action_dim"],
                "config": config_lib.flat_fields(self.cfg), "counters": dict(self.counters), "stats": self.stats,
                "learner": self.learner.state_dict(), "rng": checkpoints.rng_state(),
                "replay": checkpoints.replay_state(self.rb, self.undo_window, self.path(REPLAY_DIR))}
        # The policy first: a kill between the two leaves the older checkpoint, which a resume rewrites anyway.
        checkpoints.save_checkpoint(self.path(POLICY_FILE), self.policy_file())
        checkpoints.save_checkpoint(self.path(CHECKPOINT_FILE), data)

    def add_batch(self, batch):
        from laelaps_dmc.learning import agent as agent_lib, run_log
        n = batch.numel()
        self.counters["step"] += n
        self.counters["batches"] += 1
        self.rb.extend(batch.select(*agent_lib.REPLAY_KEYS))
        for row in run_log.episode_records(batch):
            self.counters["episodes"] += 1
            self.stats["last_episode"] = row
            self._log("episode", **row)
        return n

    def learn(self, n_updates: int) -> Dict[str, float]:
        outs = [self.learner.update(self.rb.sample()) for _ in range(n_updates)]
        self.counters["updates"] += n_updates
        # Means over the block; a key no update of the block returned (e.g. CrossQ's delayed actor) is left out.
        mean = {k: float(torch.stack([o[k] for o in outs if k in o]).mean()) for k in self.learner.LOG_KEYS
                if any(k in o for o in outs)}
        self.stats["last_losses"] = mean
        return mean

    def evaluate(self):
        """The same `eval_episodes` seeded episodes every time (the eval env is reseeded), logged with the training
        wall-clock so far. Returns the seconds it took, which are not training time."""
        t0 = time.perf_counter()
        self.eval_env.set_seed(self.cfg.seed + 10_000)
        result = evaluate(self.eval_env, self.learner.policy, self.cfg.eval_episodes)
        result["train_seconds"] = self.counters["train_seconds"]
        self.stats["last_eval"] = result
        self._log("eval", **result)
        self._keep_if_best(result)
        return time.perf_counter() - t0

    def _keep_if_best(self, result):
        """Writes best_policy.pt when this evaluation beats the best so far by --keep_best."""
        criterion = self.cfg.keep_best
        score = evaluation_score(result, criterion)
        if score is None or not _beats(score, criterion, self.stats.get("best_eval")):
            return
        self.stats["best_eval"] = {"criterion": criterion, "score": score, "step": self.counters["step"],
                                   **{k: float(result[k]) for k in BEST_EVAL_KEYS if result.get(k) is not None}}
        checkpoints.save_checkpoint(self.path(BEST_POLICY_FILE),
                                    {**self.policy_file(), "evaluation": dict(self.stats["best_eval"])})

    def _log(self, kind, **values):
        self.log.log(kind, self.counters["step"], updates=self.counters["updates"],
                     episodes=self.counters["episodes"], **values)


#: The evaluation means that best_policy.pt and the checkpoint's stats keep beside the score.
BEST_EVAL_KEYS = ("return", "cost_of_transport", "success", "speed", "max_abs_yaw", "train_seconds")


def evaluation_score(result: Dict[str, Any], criterion: str) -> Optional[float]:
    """How good an evaluation is under --keep_best, higher is better; None: it cannot be the best.

    return: the mean evaluation return. cost_of_transport: minus the mean CoT, and only for an evaluation in which
    every episode reached the goal (a policy that falls short walks less far and can look cheap). A value that is
    missing or not finite never qualifies.
    """
    if criterion == "none":
        return None
    if criterion == "return":
        value = result.get("return")
    elif criterion == "cost_of_transport":
        cot = result.get("cost_of_transport")
        value = None if cot is None or result.get("success") != 1.0 else -float(cot)
    else:
        raise ValueError(f"keep_best={criterion!r}; valid values: {list(config_lib.KEEP_BEST)}")
    return float(value) if value is not None and math.isfinite(float(value)) else None


def _beats(score: float, criterion: str, best: Optional[Dict[str, Any]]) -> bool:
    """A score under `criterion` beats the recorded best (always, when that was kept by another criterion)."""
    return not best or best.get("criterion") != criterion or score > best["score"]


def _best_evaluation(path: str) -> Optional[Dict[str, Any]]:
    """The "evaluation" that a best_policy.pt records, or None when there is no readable one."""
    if not os.path.isfile(path):
        return None
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # a truncated file is not a bar to clear; the next best evaluation rewrites it
        return None
    evaluation = data.get("evaluation") if isinstance(data, dict) else None
    return dict(evaluation) if isinstance(evaluation, dict) and "score" in evaluation else None


def evaluate(env, policy, episodes: int) -> Dict[str, float]:
    """Deterministic episodes (the TanhNormal's tanh(mean)); the means of their episode records."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from laelaps_dmc.learning import run_log
    rows = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            rollout = env.rollout(max_steps=1_000_000, policy=policy, break_when_any_done=True,
                                  auto_cast_to_device=True)
            rows += run_log.episode_records(rollout.reshape(-1)[-1:])
    return {**run_log.mean_record(rows), "episodes_in_eval": len(rows)}


# ====================================================================================================================
# Training
# ====================================================================================================================

def _check_device(device: str):
    try:
        torch.device(device)
    except RuntimeError as e:
        raise cli.FlagError(f"--device={device!r} is not a torch device ({e})") from None
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise cli.FlagError(f"--device={device!r} but CUDA is not available; use --device=cpu")


def _quiet_libraries():
    """TorchRL logs an INFO line (with terminal colour codes, even into files) for each storage it creates."""
    import logging
    logging.getLogger("torchrl").setLevel(logging.WARNING)


def _seed_everything(seed: int):
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def env_arguments(cfg: RunConfig) -> Dict[str, Any]:
    """`torchrl_env.make_env` keyword arguments of the run: task and environment kwargs, the action prior [m]."""
    from laelaps_dmc.learning import action_prior
    try:
        task = suite.build_task(cfg.task, **cfg.task_kwargs)
    except (TypeError, ValueError) as e:
        raise cli.FlagError(f"cannot build task {cfg.task!r} with --task_kwargs={cfg.task_kwargs}: {e}") from None
    spec = task.action_spec(None)
    try:
        prior = action_prior.resolve(cfg.learner.action_prior, spec.minimum, spec.maximum, task.nominal_action)
    except (ValueError, FileNotFoundError) as e:
        raise cli.FlagError(f"--action_prior={cfg.learner.action_prior!r}: {e}") from None
    return {"task_kwargs": cfg.task_kwargs, "environment_kwargs": cfg.environment_kwargs,
            "action_prior": None if prior is None else prior.tolist()}


def _build(cfg: RunConfig, ckpt, saved_json):
    """The eval env, learner, replay buffer, log and `Run` of a (fresh or resumed) run."""
    from laelaps_dmc.learning import agent as agent_lib, learners, run_log, torchrl_env
    env_kwargs = env_arguments(cfg)
    try:
        eval_env = torchrl_env.make_env(cfg.task, cfg.seed + 10_000, **env_kwargs)
    except (TypeError, ValueError) as e:
        raise cli.FlagError(f"cannot build task {cfg.task!r} with {env_kwargs}: {e}") from None
    low, high = torchrl_env.physical_action_bounds(eval_env)  # the agent acts in [-1, 1]
    env_info = {"obs_dim": torchrl_env.flat_observation_dim(eval_env),
                "action_dim": int(eval_env.action_spec_unbatched.shape[-1]),
                "observation_keys": list(torchrl_env.observation_keys(eval_env.base_env.composer_env)),
                "action_low": low.tolist(), "action_high": high.tolist(), "action_prior": env_kwargs["action_prior"]}
    if ckpt is not None:
        checkpoints.check_checkpoint(ckpt, os.path.join(cfg.logdir, CHECKPOINT_FILE), task=cfg.task,
                                     obs_dim=env_info["obs_dim"],
                                     action_dim=env_info["action_dim"])
    learner = learners.make_learner(cfg.learner, eval_env, cfg.device)
    replay = agent_lib.make_replay_buffer(cfg.learner.buffer_size, cfg.learner.batch_size,
                                          scratch_dir=os.path.join(cfg.logdir, REPLAY_DIR), existing=ckpt is not None)
    config_json = _provenance(cfg, saved_json, learner, env_info)
    resume_step = int(ckpt["counters"]["step"]) if ckpt is not None else None
    os.makedirs(cfg.logdir, exist_ok=True)
    log = run_log.MetricsLog(cfg.logdir, run_log.csv_columns(learner.LOG_KEYS), resume_step=resume_step)
    run = Run(cfg, learner, replay, eval_env, env_info, config_json, log)
    if ckpt is not None:
        run.restore(ckpt)
        config_json["resumes"].append({"step": resume_step, "time": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                   time.gmtime()),
                                       "git": config_json["git"]})
        run._log("resume", buffer_size=len(replay))
        print(f"resumed {cfg.logdir} at step {resume_step} ({run.counters['updates']} updates, replay buffer "
              f"{len(replay)} rows)", flush=True)
    checkpoints.write_json(run.path(CONFIG_FILE), config_json)
    return run


def train(cfg: RunConfig, resume: bool = False, explicit: Sequence[str] = ()) -> Dict[str, Any]:
    """Runs (or resumes) training as configured; returns the final counters and last evaluation."""
    cfg, saved_json = resolve_logdir(cfg, resume, set(explicit))
    _check_device(cfg.device)
    ckpt = checkpoints.load_checkpoint(os.path.join(cfg.logdir, CHECKPOINT_FILE)) if resume else None
    if ckpt is not None:
        checkpoints.check_checkpoint(ckpt, os.path.join(cfg.logdir, CHECKPOINT_FILE), task=cfg.task)
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    _seed_everything(cfg.seed)
    _quiet_libraries()
    run = _build(cfg, ckpt, saved_json)
    if run.counters["step"] >= cfg.total_steps or _TrainClock(run.counters).over(cfg.max_train_seconds):
        print(f"{cfg.logdir}: already at step {run.counters['step']} >= --total_steps {cfg.total_steps}; nothing "
              "to do", flush=True)
        run.checkpoint()
        run.log.close()
        return {**run.counters, "last_eval": run.stats["last_eval"]}
    stopped = _loop(run)
    if stopped:
        print(f"stopped by signal at step {run.counters['step']}; checkpoint written, continue with --resume",
              flush=True)
        run.log.close()
        return {**run.counters, "last_eval": run.stats["last_eval"], "stopped": True}
    run.evaluate()
    result = run.stats["last_eval"]
    run.checkpoint()  # again, so the checkpoint's stats hold the final evaluation
    run.log.close()
    run.eval_env.close()
    cot = result.get("cost_of_transport")
    print(f"done: {run.counters['step']} steps, {run.counters['updates']} updates, {run.counters['episodes']} "
          f"episodes; final eval return {result.get('return', float('nan')):.3f}, distance "
          f"{result.get('distance', float('nan')):.3f} m, CoT {'undefined' if cot is None else f'{cot:.3f}'}; "
          f"outputs in {cfg.logdir}", flush=True)
    best = run.stats.get("best_eval")
    if best:
        best_cot = best.get("cost_of_transport")
        print(f"best evaluation by {best['criterion']}: step {best['step']}, return {best['return']:.3f}, CoT "
              f"{'undefined' if best_cot is None else f'{best_cot:.3f}'}, reached the goal {best['success']:.0%}; "
              f"its actor is {os.path.join(cfg.logdir, BEST_POLICY_FILE)}", flush=True)
    return {**run.counters, "last_eval": result}


def _progress_bar(run: Run):
    if not run.cfg.progress:
        return None
    from tqdm import tqdm
    return tqdm(total=run.cfg.total_steps, initial=run.counters["step"], unit="step", dynamic_ncols=True,
                mininterval=2.0, smoothing=0.05, desc=run.cfg.task)


def _show_progress(pbar, run: Run, n: int):
    if pbar is None:
        return
    pbar.update(n)
    ep, postfix = run.stats["last_episode"], {}
    if ep:
        cot = ep.get("cost_of_transport")
        postfix = {"ret": f"{ep['return']:.2f}", "dist": f"{ep['distance']:.2f}",
                   "CoT": "-" if cot is None else f"{cot:.2f}"}  # undefined until an episode moves forward
    if run.stats["last_losses"].get("alpha") is not None:
        postfix["alpha"] = f"{run.stats['last_losses']['alpha']:.3f}"
    pbar.set_postfix(postfix, refresh=False)


class _TrainClock:
    """Training wall-clock in `counters["train_seconds"]`, summed over resumes, evaluations excluded."""

    def __init__(self, counters):
        self.counters = counters
        self._last = time.perf_counter()

    def tick(self):
        now = time.perf_counter()
        self.counters["train_seconds"] += now - self._last
        self._last = now

    def exclude(self, seconds: float):
        """Evaluation time is measurement, not training: skip it."""
        self._last += seconds

    def over(self, limit: float) -> bool:
        return bool(limit) and self.counters["train_seconds"] >= limit

    def next_multiple(self, period: float):
        return (self.counters["train_seconds"] // period + 1) * period if period else None


def _loop(run: Run) -> bool:
    """Collect, store, learn, evaluate and checkpoint until --total_steps or a stop signal. True when stopped."""
    from laelaps_dmc.learning import agent as agent_lib
    cfg, counters = run.cfg, run.counters
    env_kwargs = env_arguments(cfg)
    learning_starts = cfg.learner.learning_starts
    # Seeds of the collector envs differ per resume so a resumed run does not replay the same episodes.
    seed, random_frames = cfg.seed + 1000 * counters["resumes"], max(0, learning_starts - counters["step"])
    if cfg.backend == "mjx":
        try:
            from laelaps_dmc.mjx.torchrl_env import make_mjx_collector
            collector = make_mjx_collector(
                cfg.task, run.learner.policy, num_envs=cfg.num_envs, frames_per_batch=cfg.frames_per_batch,
                init_random_frames=random_frames, seed=seed, device=cfg.device, task_kwargs=cfg.task_kwargs,
                environment_kwargs=cfg.environment_kwargs, action_prior=env_kwargs["action_prior"])
        except (ImportError, ValueError) as e:
            raise cli.FlagError(f"--backend mjx: {e}") from None
    else:
        collector = agent_lib.make_collector(
            agent_lib.env_factory(cfg.task, None, **env_kwargs), run.learner.policy, num_workers=cfg.num_workers,
            frames_per_batch=cfg.frames_per_batch, init_random_frames=random_frames, total_frames=-1, seed=seed,
            device=cfg.device, asynchronous=cfg.async_collection)
    pbar = _progress_bar(run)
    t_start, step_start = time.time(), counters["step"]
    timing = {"collect": 0.0, "learn": 0.0}  # seconds waiting for batches / in gradient steps + weight sync
    every = lambda period: (counters["step"] // period + 1) * period
    next_ckpt = every(cfg.checkpoint_every)
    next_eval = every(cfg.eval_every) if cfg.eval_every else None
    clock = _TrainClock(counters)
    next_timed_eval = clock.next_multiple(cfg.eval_every_seconds)
    stop = _StopFlag()
    try:
        with stop:
            batches = iter(collector)
            while True:
                t0 = time.perf_counter()
                batch = next(batches, None)
                timing["collect"] += time.perf_counter() - t0
                if batch is None:
                    break
                n = run.add_batch(batch.reshape(-1))
                # SB3 trains after every step once num_timesteps > learning_starts: utd gradient steps per step.
                n_updates = int(round(max(0, counters["step"] - learning_starts) * cfg.learner.utd_ratio)) \
                    - counters["updates"]
                if n_updates > 0:
                    t0 = time.perf_counter()
                    losses = run.learn(n_updates)
                    collector.update_policy_weights_()
                    timing["learn"] += time.perf_counter() - t0
                    elapsed = max(time.time() - t_start, 1e-9)
                    run._log("update", steps_per_s=(counters["step"] - step_start) / elapsed,
                             buffer_size=len(run.rb), time_collect=timing["collect"], time_learn=timing["learn"],
                             learner_share=timing["learn"] / elapsed, **losses)
                _show_progress(pbar, run, n)
                clock.tick()
                finished = counters["step"] >= cfg.total_steps or clock.over(cfg.max_train_seconds)
                if next_eval is not None and counters["step"] >= next_eval and not finished:
                    clock.exclude(run.evaluate())
                    next_eval = every(cfg.eval_every)
                if next_timed_eval is not None and counters["train_seconds"] >= next_timed_eval and not finished:
                    clock.exclude(run.evaluate())
                    next_timed_eval = clock.next_multiple(cfg.eval_every_seconds)
                if counters["step"] >= next_ckpt or finished or stop.requested:
                    run.checkpoint()
                    next_ckpt = every(cfg.checkpoint_every)
                if finished or stop.requested:
                    break
    finally:
        collector.shutdown()
        if pbar is not None:
            pbar.close()
    return stop.requested


def run(f: flags.FlagValues):
    """The tool on parsed flag values `f`."""
    cfg, explicit = config_from_flags(f)
    train(cfg, resume=f.resume, explicit=explicit)


if __name__ == "__main__":
    cli.run_tool(define_flags, run)
