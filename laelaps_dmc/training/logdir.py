"""The run's directory: its file names, --logdir checked against --resume, and config.json's provenance.

On --resume the saved configuration wins for every field not given explicitly; it warns in one line when
config.json's mujoco / dm-control versions are not the installed ones.

The files under --logdir, and what each holds, are listed in `laelaps_dmc.train`'s docstring (the text --help
prints); their names are the constants below.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import Any, Dict

from laelaps_dmc import cli, config as config_lib, versions as versions_lib
from laelaps_dmc.learning import checkpoints
from laelaps_dmc.learning.checkpoints import CheckpointError
from laelaps_dmc.config import RunConfig

CONFIG_FILE, CHECKPOINT_FILE, POLICY_FILE, REPLAY_DIR = "config.json", "checkpoint.pt", "policy.pt", "replay_buffer"
BEST_POLICY_FILE = "best_policy.pt"
#: --keep_eval_actors: every evaluation's actor, eval_actors/step_<step>.pt
EVAL_ACTORS_DIR = "eval_actors"


def git_commit():
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                                timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return {"commit": commit or "unknown", "dirty": bool(dirty)}
    except (OSError, subprocess.SubprocessError):
        return {"commit": "unknown", "dirty": None}


def library_versions():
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


def provenance(cfg: RunConfig, saved_json, learner, env_info) -> Dict[str, Any]:
    """config.json: the RunConfig plus what the run needs to be reproduced and its policy rebuilt."""
    from laelaps_dmc.learning import torchrl_env
    out = cfg.to_dict()
    out.update(env_info)
    out.update(learner.describe())
    out.update({"logdir": os.path.abspath(cfg.logdir), "versions": library_versions(), "git": git_commit(),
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
