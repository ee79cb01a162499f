r"""Trains SAC (TorchRL) on a Laelaps trotting task: `python -m laelaps_dmc.train`.

    python -m laelaps_dmc.train                                    # trot_energy, the paper's settings
    python -m laelaps_dmc.train --task trot --seed 1 --logdir runs/trot_s1
    python -m laelaps_dmc.train --logdir runs/trot_s1 --resume     # continue a killed run

Outputs under --logdir:
  config.json     every setting, library versions, git commit (and the resumes)
  metrics.csv     one row per episode (kind=episode), per update block (kind=update), per evaluation (kind=eval),
                  per resume (kind=resume)
  events.*        TensorBoard scalars, only when `tensorboard` is installed
  checkpoint.pt   networks, target networks, optimisers, alpha, counters, RNG states and the replay buffer's
                  state (its rows live memory-mapped in replay_buffer/), written atomically
  policy.pt       the actor alone, for `laelaps_dmc.load_policy`
  replay_buffer/  the memory-mapped replay storage

Defaults, their sources and the checkpoint format: BUILD_NOTES.md, "Training".
"""

from __future__ import annotations

import csv
import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from importlib import metadata
from typing import Any, Dict, Optional

import numpy as np
import torch
from absl import app, flags

from laelaps_dmc import suite

TASKS = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
CHECKPOINT_FORMAT = "laelaps_dmc.sac_checkpoint"
CHECKPOINT_VERSION = 1
CONFIG_FILE, METRICS_FILE, CHECKPOINT_FILE, POLICY_FILE, REPLAY_DIR = (
    "config.json", "metrics.csv", "checkpoint.pt", "policy.pt", "replay_buffer")

FLAGS = flags.FLAGS
flags.DEFINE_enum("task", "trot_energy", TASKS, "Laelaps task to train on (laelaps_dmc.suite).")
flags.DEFINE_integer("seed", 0, "Seed of torch, numpy, python and the environments.")
flags.DEFINE_integer("total_steps", 20_000, "Agent (environment) steps to train for, all workers together. One agent "
                     "step is 0.5 s of simulated time; 20000 steps (~330 episodes of 30 s) take ~35 min on 2 CPU "
                     "cores.", lower_bound=1)
flags.DEFINE_string("logdir", None, "Output directory (default runs/<task>_sac_seed<seed>).")
flags.DEFINE_integer("num_workers", 1, "Environment processes feeding the one learner (>1: MultiSyncCollector).",
                     lower_bound=1)
flags.DEFINE_integer("eval_every", 2000, "Run a deterministic evaluation every this many steps (and at the end); "
                     "0 disables the periodic ones.", lower_bound=0)
flags.DEFINE_integer("eval_episodes", 2, "Episodes per evaluation.", lower_bound=1)
flags.DEFINE_integer("checkpoint_every", 2000, "Write checkpoint.pt and policy.pt every this many steps (and at "
                     "the end).", lower_bound=1)
flags.DEFINE_bool("resume", False, "Continue the run in --logdir from its checkpoint.pt; fails if there is none.")
flags.DEFINE_string("device", "cpu", "Torch device of the learner and the policy (cpu, cuda, cuda:1, ...); the "
                    "physics always runs on the CPU.")
flags.DEFINE_integer("torch_threads", 0, "torch.set_num_threads for the learner process (0: torch's default).",
                     lower_bound=0)
# --- SAC (paper section 3 and Stable Baselines 3 defaults; see BUILD_NOTES.md, "Training") ---------------------------------
flags.DEFINE_integer("buffer_size", 100_000, "Replay buffer capacity (paper).", lower_bound=1)
flags.DEFINE_integer("batch_size", 256, "Minibatch size (paper).", lower_bound=1)
flags.DEFINE_float("lr", 3e-4, "Adam learning rate of actor, critics and entropy coefficient (paper).",
                   lower_bound=0.0)
flags.DEFINE_float("gamma", 0.99, "Discount (SB3 default).", lower_bound=0.0, upper_bound=1.0)
flags.DEFINE_float("tau", 0.005, "Soft target update coefficient (SB3 default).", lower_bound=0.0, upper_bound=1.0)
flags.DEFINE_integer("learning_starts", 100, "Uniformly random steps before learning starts (SB3 default).",
                     lower_bound=0)
flags.DEFINE_float("utd_ratio", 1.0, "Gradient steps per environment step (SB3: train_freq=1, gradient_steps=1).",
                   lower_bound=0.0)
flags.DEFINE_float("alpha_init", 1.0, "Initial entropy coefficient (SB3 'auto' starts at 1.0).", lower_bound=0.0)
flags.DEFINE_float("target_entropy", -12.0, "Target entropy of the automatic entropy tuning (SB3: -dim(action)).")
flags.DEFINE_list("hidden_sizes", ["256", "256"], "Hidden layer sizes of actor and critics (SB3 default).")
flags.DEFINE_enum("activation", "relu", ["relu", "tanh", "elu"], "Hidden activation (SB3 default ReLU).")
flags.DEFINE_integer("frames_per_batch", 10, "Environment steps per collector batch; the batch's gradient steps "
                     "follow it (the policy lags by at most this many steps). A multiple of --num_workers.",
                     lower_bound=1)
flags.DEFINE_string("task_kwargs", "{}", "JSON dict of suite.load task_kwargs, e.g. '{\"time_limit\": 5.0}'.")
flags.DEFINE_string("environment_kwargs", "{}", "JSON dict of suite.load environment_kwargs.")
flags.DEFINE_bool("progress", True, "Show the tqdm progress bar.")

#: Settings that define a run: on --resume, explicitly passing a different value is an error.
IDENTITY_KEYS = ("task", "seed", "buffer_size", "batch_size", "lr", "gamma", "tau", "learning_starts", "utd_ratio",
                 "alpha_init", "target_entropy", "hidden_sizes", "activation", "task_kwargs", "environment_kwargs")
RUN_KEYS = IDENTITY_KEYS + ("total_steps", "num_workers", "eval_every", "eval_episodes", "checkpoint_every",
                            "device", "torch_threads", "frames_per_batch", "progress")

CSV_COLUMNS = ("kind", "step", "updates", "episodes", "wall_time", "return", "length", "distance",
               "cost_of_transport", "energy_total", "energy_mechanical", "energy_electrical", "success", "fallen",
               "terminated", "loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy", "steps_per_s",
               "buffer_size", "episodes_in_eval", "time_collect", "time_learn", "learner_share")


class TrainError(ValueError):
    """A bad setting, logdir or checkpoint: reported as one clear line, without a traceback."""


# ====================================================================================================================
# Configuration and logdir
# ====================================================================================================================

def _parse_json_dict(name: str, text: str) -> Dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise TrainError(f"--{name} is not valid JSON ({e}): {text!r}") from None
    if not isinstance(value, dict):
        raise TrainError(f"--{name} must be a JSON object (dict), got {text!r}")
    return value


def config_from_flags() -> Dict[str, Any]:
    cfg = {k: FLAGS[k].value for k in RUN_KEYS}
    try:
        cfg["hidden_sizes"] = [int(h) for h in FLAGS.hidden_sizes]
    except ValueError:
        raise TrainError(f"--hidden_sizes must be integers, got {FLAGS.hidden_sizes}") from None
    if not cfg["hidden_sizes"] or min(cfg["hidden_sizes"]) < 1:
        raise TrainError(f"--hidden_sizes must be positive integers, got {FLAGS.hidden_sizes}")
    cfg["task_kwargs"] = _parse_json_dict("task_kwargs", FLAGS.task_kwargs)
    cfg["environment_kwargs"] = _parse_json_dict("environment_kwargs", FLAGS.environment_kwargs)
    cfg["logdir"] = FLAGS.logdir or os.path.join("runs", f"{cfg['task']}_sac_seed{cfg['seed']}")
    cfg["resume"] = FLAGS.resume
    cfg["explicit"] = sorted(k for k in RUN_KEYS if FLAGS[k].present)
    return cfg


def check_config(cfg):
    if cfg["task"] not in TASKS:
        raise TrainError(f"unknown task {cfg['task']!r}; valid tasks: {list(TASKS)}")
    if cfg["total_steps"] < 1:
        raise TrainError(f"--total_steps must be >= 1, got {cfg['total_steps']}")
    if cfg["frames_per_batch"] % cfg["num_workers"]:
        raise TrainError(f"--frames_per_batch={cfg['frames_per_batch']} must be a multiple of "
                         f"--num_workers={cfg['num_workers']}")
    if cfg["batch_size"] > cfg["buffer_size"]:
        raise TrainError(f"--batch_size={cfg['batch_size']} exceeds --buffer_size={cfg['buffer_size']}")
    if cfg["device"].startswith("cuda") and not torch.cuda.is_available():
        raise TrainError(f"--device={cfg['device']} but CUDA is not available")
    try:
        torch.device(cfg["device"])
    except RuntimeError as e:
        raise TrainError(f"bad --device {cfg['device']!r}: {e}") from None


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
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise TrainError(f"cannot read {path}: {e}") from None


def _atomic_write_bytes(path, write_fn):
    """Writes via `write_fn(file)` to a temporary file in the same directory, fsyncs it, then renames it."""
    tmp = f"{path}.tmp.{os.getpid()}"
    try:
        with open(tmp, "wb") as f:
            write_fn(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    _fsync_dir(os.path.dirname(os.path.abspath(path)))


def _fsync_dir(path):
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_json(path, data):
    _atomic_write_bytes(path, lambda f: f.write(json.dumps(data, indent=2, sort_keys=True).encode()))


def prepare_logdir(cfg) -> Optional[Dict[str, Any]]:
    """Checks --logdir against --resume; merges the saved settings on resume. Returns the saved config or None."""
    logdir = cfg["logdir"]
    config_path = os.path.join(logdir, CONFIG_FILE)
    ckpt_path = os.path.join(logdir, CHECKPOINT_FILE)
    has_run = any(os.path.exists(os.path.join(logdir, f)) for f in (CONFIG_FILE, CHECKPOINT_FILE, REPLAY_DIR))
    if not cfg["resume"]:
        if has_run:
            saved_task = _read_json(config_path).get("task") if os.path.exists(config_path) else None
            if saved_task is not None and saved_task != cfg["task"]:
                raise TrainError(f"--logdir {logdir} holds a run of task {saved_task!r}, not {cfg['task']!r}; "
                                 "choose another --logdir (or pass --resume to continue that run)")
            raise TrainError(f"--logdir {logdir} already holds a run; pass --resume to continue it or choose "
                             "another --logdir")
        return None
    if not os.path.exists(ckpt_path):
        raise TrainError(f"--resume: no checkpoint at {ckpt_path}; nothing to resume (drop --resume to start a "
                         "fresh run in a new --logdir)")
    if not os.path.exists(config_path):
        raise TrainError(f"--resume: {config_path} is missing; cannot tell which run {logdir} holds")
    saved = _read_json(config_path)
    for key in IDENTITY_KEYS:
        if key in cfg["explicit"] and key in saved and cfg[key] != saved[key]:
            raise TrainError(f"--resume: {logdir} holds a run with {key}={saved[key]!r}, but --{key}={cfg[key]!r} "
                             "was given; drop the flag or choose another --logdir")
    for key in RUN_KEYS:
        if key not in cfg["explicit"] and key in saved:
            cfg[key] = saved[key]
    return saved


# ====================================================================================================================
# Logging
# ====================================================================================================================

class MetricsLog:
    """metrics.csv (fixed columns; blank where a row kind has no value) and optional TensorBoard scalars."""

    def __init__(self, logdir, resume_step: Optional[int] = None):
        self.path = os.path.join(logdir, METRICS_FILE)
        if resume_step is not None and os.path.exists(self.path):
            self._truncate_after(resume_step)
        new = not os.path.exists(self.path) or os.path.getsize(self.path) == 0
        self._file = open(self.path, "a", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        if new:
            self._writer.writeheader()
            self._file.flush()
        self.tensorboard = None
        try:
            from torch.utils.tensorboard import SummaryWriter  # needs the `tensorboard` package
            self.tensorboard = SummaryWriter(log_dir=logdir)
        except Exception:  # ImportError when tensorboard is not installed
            self.tensorboard = None

    def _truncate_after(self, step):
        """Drops rows logged after the checkpoint (they are repeated by the resumed run)."""
        with open(self.path, newline="") as f:
            text = f.read()
        if text and not text.endswith("\n"):  # a row cut short by the kill: drop it
            text = text[: text.rfind("\n") + 1]
        rows = list(csv.DictReader(text.splitlines()))
        keep = [r for r in rows if r.get("step") not in (None, "") and int(float(r["step"])) <= step]

        def write(f):
            text = _StringWriter()
            w = csv.DictWriter(text, fieldnames=CSV_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(keep)
            f.write(text.getvalue().encode())
        _atomic_write_bytes(self.path, write)

    def log(self, kind: str, step: int, **values):
        row = {"kind": kind, "step": int(step), "wall_time": f"{time.time():.3f}"}
        for k, v in values.items():
            if isinstance(v, float):
                row[k] = f"{v:.6g}"
            else:
                row[k] = v
        self._writer.writerow(row)
        self._file.flush()
        if self.tensorboard is not None:
            for k, v in values.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool) and k not in ("updates", "episodes"):
                    self.tensorboard.add_scalar(f"{kind}/{k}", v, step)

    def close(self):
        self._file.close()
        if self.tensorboard is not None:
            self.tensorboard.close()


class _StringWriter:
    def __init__(self):
        self._parts = []

    def write(self, s):
        self._parts.append(s)

    def getvalue(self):
        return "".join(self._parts)


def _f(x) -> float:
    return float(x.item() if hasattr(x, "item") else x)


def episode_rows(batch):
    """Per finished episode in a flat collector batch: return, length, distance, CoT, energies, success."""
    done = batch["next", "done"].reshape(-1)
    rows = []
    for i in torch.nonzero(done).flatten().tolist():
        nxt = batch[i]["next"]
        m = nxt["metrics"]
        rows.append({
            "return": _f(nxt["episode_reward"]), "length": int(nxt["step_count"].item()),
            "distance": _f(m["episode_distance"]), "cost_of_transport": _f(m["cost_of_transport"]),
            "energy_total": _f(m["episode_energy_total"]), "energy_mechanical": _f(m["episode_energy_mechanical"]),
            "energy_electrical": _f(m["episode_energy_electrical"]), "success": _f(m["success"]),
            "fallen": _f(m["fallen"]), "terminated": int(bool(nxt["terminated"].item())),
        })
    return rows


def _mean(values):
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(values)) if values else float("nan")


def evaluate(env, actor, episodes: int):
    """Deterministic episodes (the TanhNormal's tanh(mean)); the mean of the episode rows."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    rows = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            rollout = env.rollout(max_steps=1_000_000, policy=actor, break_when_any_done=True,
                                  auto_cast_to_device=True)
            rows += episode_rows(rollout.reshape(-1)[-1:])
    out = {k: _mean([r[k] for r in rows]) for k in rows[0]} if rows else {}
    out["episodes_in_eval"] = len(rows)
    return out


# ====================================================================================================================
# Checkpoints and the memory-mapped replay buffer
# ====================================================================================================================

def _numpy_rng_state():
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {"name": name, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
            "has_gauss": int(has_gauss), "cached_gaussian": float(cached)}


def _set_numpy_rng_state(s):
    np.random.set_state((s["name"], s["keys"].numpy().astype(np.uint32), s["pos"], s["has_gauss"],
                         s["cached_gaussian"]))


def _python_rng_state():
    version, internal, gauss = random.getstate()
    return {"version": version, "internal": list(internal), "gauss": gauss}


def _set_python_rng_state(s):
    random.setstate((s["version"], tuple(s["internal"]), s["gauss"]))


def _fsync_tree(path):
    for root, _, files in os.walk(path):
        for name in files:
            try:
                fd = os.open(os.path.join(root, name), os.O_RDONLY)
            except OSError:
                continue
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def _flat_keys(td):
    return {"/".join(k) if isinstance(k, tuple) else k: v
            for k, v in td.items(include_nested=True, leaves_only=True)}


def replay_state(rb, window: int, scratch_dir: Optional[str]) -> Dict[str, Any]:
    """The replay buffer's bookkeeping plus an undo log of the rows the next `window` writes will overwrite.

    Rows written after this checkpoint land in the memory-mapped files before the next checkpoint exists. A resume
    resets the length and cursor to the values here; for a full (wrapped) buffer the undo log puts back the rows
    those writes overwrote, so the buffer is exactly the checkpoint's.
    """
    storage, writer = rb._storage, rb._writer  # pylint: disable=protected-access
    n, capacity, cursor = len(storage), int(storage.max_size), int(writer._cursor)  # pylint: disable=protected-access
    state = {"len": n, "capacity": capacity, "cursor": cursor,
             "write_count": int(writer._write_count), "undo_index": torch.zeros(0, dtype=torch.long),  # pylint: disable=protected-access
             "undo": {}, "keys": []}
    if n == 0:
        return state
    if scratch_dir:
        _fsync_tree(scratch_dir)
    idx = (cursor + torch.arange(min(window, capacity))) % capacity
    idx = idx[idx < n]
    state["keys"] = sorted(_flat_keys(storage._storage))  # pylint: disable=protected-access
    if len(idx):
        rows = storage._storage[idx]  # pylint: disable=protected-access
        state["undo_index"] = idx
        state["undo"] = {k: torch.as_tensor(v).clone() for k, v in _flat_keys(rows).items()}
    return state


def restore_replay(rb, state, scratch_dir: str):
    """Reopens the memory-mapped rows under `scratch_dir` and rewinds them to the checkpoint's `state`."""
    from tensordict import TensorDict
    storage, writer = rb._storage, rb._writer  # pylint: disable=protected-access
    if int(state["capacity"]) != int(storage.max_size):
        raise TrainError(f"checkpoint replay buffer has capacity {state['capacity']}, the run {storage.max_size}")
    if state["len"] > 0:
        try:
            data = TensorDict.load_memmap(scratch_dir)
        except Exception as e:
            raise TrainError(f"cannot open the replay buffer files in {scratch_dir} that the checkpoint refers to "
                             f"({type(e).__name__}: {e})") from None
        if data.batch_size[:1] != torch.Size([state["capacity"]]) or sorted(_flat_keys(data)) != list(state["keys"]):
            raise TrainError(f"the replay buffer files in {scratch_dir} do not match the checkpoint (shape "
                             f"{tuple(data.batch_size)}, keys {sorted(_flat_keys(data))})")
        idx = state["undo_index"]
        if len(idx):
            for key, value in state["undo"].items():
                data.get(tuple(key.split("/")))[idx] = value
        storage._storage = data  # pylint: disable=protected-access
        storage.initialized = True
        storage._len = int(state["len"])  # pylint: disable=protected-access
    writer._cursor = int(state["cursor"])  # pylint: disable=protected-access
    writer._write_count = int(state["write_count"])  # pylint: disable=protected-access


def save_checkpoint(path, data):
    _atomic_write_bytes(path, lambda f: torch.save(data, f))


def load_checkpoint(path) -> Dict[str, Any]:
    """torch.load(weights_only=True) with clear errors for missing, truncated or foreign files."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise TrainError(f"checkpoint {path} is corrupt or truncated ({type(e).__name__}: {str(e)[:200]}); "
                         "restore it from a copy or start a new run in another --logdir") from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise TrainError(f"{path} is not a laelaps_dmc SAC checkpoint")
    if int(data.get("version", -1)) != CHECKPOINT_VERSION:
        raise TrainError(f"checkpoint {path} has version {data.get('version')}; expected {CHECKPOINT_VERSION}")
    return data


def check_checkpoint(data, path, *, task, obs_dim=None, action_dim=None):
    if data["task"] != task:
        raise TrainError(f"checkpoint {path} is for task {data['task']!r}, not {task!r}")
    if obs_dim is not None and int(data["obs_dim"]) != int(obs_dim):
        raise TrainError(f"checkpoint {path} has observation size {data['obs_dim']}, the environment {obs_dim}")
    if action_dim is not None and int(data["action_dim"]) != int(action_dim):
        raise TrainError(f"checkpoint {path} has action size {data['action_dim']}, the environment {action_dim}")


# ====================================================================================================================
# Training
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


def train(cfg: Dict[str, Any]) -> Dict[str, Any]:
    """Runs (or resumes) training as configured; returns the final counters and last evaluation."""
    from laelaps_dmc import agent as agent_lib
    from laelaps_dmc import policy as policy_lib
    from laelaps_dmc import torchrl_env

    check_config(cfg)
    saved_config = prepare_logdir(cfg)
    check_config(cfg)  # the merged settings on resume
    logdir = cfg["logdir"]
    ckpt_path = os.path.join(logdir, CHECKPOINT_FILE)
    policy_path = os.path.join(logdir, POLICY_FILE)
    scratch_dir = os.path.join(logdir, REPLAY_DIR)
    ckpt = None
    if cfg["resume"]:
        ckpt = load_checkpoint(ckpt_path)
        check_checkpoint(ckpt, ckpt_path, task=cfg["task"])

    if cfg["torch_threads"]:
        torch.set_num_threads(cfg["torch_threads"])
    device = torch.device(cfg["device"])
    seed = int(cfg["seed"])
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)

    env_kwargs = {"task_kwargs": cfg["task_kwargs"], "environment_kwargs": cfg["environment_kwargs"]}
    try:
        eval_env = torchrl_env.make_env(cfg["task"], seed + 10_000, **env_kwargs)
    except (TypeError, ValueError) as e:
        raise TrainError(f"cannot build task {cfg['task']!r} with {env_kwargs}: {e}") from None
    obs_dim = torchrl_env.flat_observation_dim(eval_env)
    action_dim = int(eval_env.action_spec_unbatched.shape[-1])
    action_low, action_high = torchrl_env.physical_action_bounds(eval_env)  # the agent acts in [-1, 1]
    if ckpt is not None:
        check_checkpoint(ckpt, ckpt_path, task=cfg["task"], obs_dim=obs_dim, action_dim=action_dim)

    actor, qvalue = agent_lib.make_agent(eval_env, cfg["hidden_sizes"], cfg["activation"], device)
    loss, target_updater = agent_lib.make_loss(actor, qvalue, gamma=cfg["gamma"], tau=cfg["tau"],
                                               alpha_init=cfg["alpha_init"], target_entropy=cfg["target_entropy"])
    loss = loss.to(device)
    optimizers = agent_lib.make_optimizers(loss, lr=cfg["lr"])
    rb = agent_lib.make_replay_buffer(cfg["buffer_size"], cfg["batch_size"], scratch_dir=scratch_dir,
                                      existing=ckpt is not None)
    counters = {"step": 0, "updates": 0, "episodes": 0, "batches": 0, "resumes": 0}
    stats: Dict[str, Any] = {"last_episode": {}, "last_eval": {}, "last_losses": {}}

    versions, git = _versions(), _git_commit()
    config_out = {k: cfg[k] for k in RUN_KEYS}
    config_out.update({"logdir": os.path.abspath(logdir), "obs_dim": obs_dim, "action_dim": action_dim,
                       "observation_keys": list(torchrl_env.observation_keys(eval_env.base_env.composer_env)),
                       "action_low": action_low.tolist(), "action_high": action_high.tolist(),
                       "agent_action_space": "[-1, 1] (ActionScaling onto action_low..action_high)",
                       "algorithm": "SAC (torchrl SACLoss v2)", "num_qvalue_nets": 2, "loss_function": "l2",
                       "optimizer": "Adam", "replay": "TensorDictReplayBuffer(LazyMemmapStorage), uniform",
                       "versions": versions, "git": git,
                       "resumes": list(saved_config.get("resumes", [])) if saved_config else []})
    if saved_config:
        config_out["created"] = saved_config.get("created")
        config_out["versions_at_start"] = saved_config.get("versions_at_start", saved_config.get("versions"))
        config_out["git_at_start"] = saved_config.get("git_at_start", saved_config.get("git"))
    else:
        config_out["created"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())

    resume_step = None
    if ckpt is not None:
        loss.load_state_dict(ckpt["loss"])
        for name, opt in optimizers.items():
            opt.load_state_dict(ckpt["optimizers"][name])
        counters.update({k: int(v) for k, v in ckpt["counters"].items()})
        stats.update(ckpt.get("stats", {}))
        restore_replay(rb, ckpt["replay"], scratch_dir)
        if len(rb) != int(ckpt["replay"]["len"]):
            raise TrainError(f"replay buffer restored with {len(rb)} rows, the checkpoint says "
                             f"{ckpt['replay']['len']}")
        torch.set_rng_state(ckpt["rng"]["torch"])
        _set_numpy_rng_state(ckpt["rng"]["numpy"])
        _set_python_rng_state(ckpt["rng"]["python"])
        counters["resumes"] += 1
        resume_step = counters["step"]
        config_out["resumes"].append({"step": resume_step, "time": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                  time.gmtime()),
                                      "git": git, "explicit_flags": cfg["explicit"]})
    os.makedirs(logdir, exist_ok=True)
    _write_json(os.path.join(logdir, CONFIG_FILE), config_out)
    log = MetricsLog(logdir, resume_step=resume_step)
    if resume_step is not None:
        log.log("resume", resume_step, updates=counters["updates"], episodes=counters["episodes"],
                buffer_size=len(rb))
        print(f"resumed {logdir} at step {resume_step} ({counters['updates']} updates, replay buffer "
              f"{len(rb)} rows)", flush=True)

    learning_starts, total_steps = int(cfg["learning_starts"]), int(cfg["total_steps"])
    fpb = int(cfg["frames_per_batch"])
    undo_window = int(cfg["checkpoint_every"]) + fpb

    def make_policy_file():
        return policy_lib.policy_data(
            task_name=cfg["task"], obs_dim=obs_dim, action_dim=action_dim,
            observation_keys=config_out["observation_keys"], action_low=action_low,
            action_high=action_high, actor_mlp=actor.module[0].module[0],
            hidden_sizes=cfg["hidden_sizes"], activation=cfg["activation"], step=counters["step"],
            config={k: v for k, v in config_out.items() if k != "resumes"})

    def checkpoint():
        data = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "task": cfg["task"],
                "obs_dim": obs_dim, "action_dim": action_dim, "config": {k: cfg[k] for k in RUN_KEYS},
                "counters": dict(counters), "stats": stats,
                "loss": loss.state_dict(), "optimizers": {k: o.state_dict() for k, o in optimizers.items()},
                "rng": {"torch": torch.get_rng_state(), "numpy": _numpy_rng_state(),
                        "python": _python_rng_state()},
                "replay": replay_state(rb, undo_window, scratch_dir)}
        # The policy first: a kill between the two leaves the older checkpoint, which a resume rewrites anyway.
        save_checkpoint(policy_path, make_policy_file())
        save_checkpoint(ckpt_path, data)

    def update(sample):
        out = loss(sample.to(device))
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
        for opt in optimizers.values():
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in optimizers.values():
            opt.step()
        target_updater.step()
        return out.detach()

    def run_eval():
        result = evaluate(eval_env, actor, cfg["eval_episodes"])
        stats["last_eval"] = result
        log.log("eval", counters["step"], updates=counters["updates"], episodes=counters["episodes"], **result)
        return result

    if counters["step"] >= total_steps:
        print(f"{logdir}: already at step {counters['step']} >= --total_steps {total_steps}; nothing to do",
              flush=True)
        checkpoint()
        log.close()
        return {**counters, "last_eval": stats["last_eval"]}

    create_env = agent_lib.env_factory(cfg["task"], None, **env_kwargs)
    # Seeds of the collector envs differ per resume so a resumed run does not replay the same episodes.
    collector = agent_lib.make_collector(
        create_env, actor, num_workers=cfg["num_workers"], frames_per_batch=fpb,
        init_random_frames=max(0, learning_starts - counters["step"]), total_frames=-1,
        seed=seed + 1000 * counters["resumes"], device=device)

    pbar = None
    if cfg["progress"]:
        from tqdm import tqdm
        pbar = tqdm(total=total_steps, initial=counters["step"], unit="step", dynamic_ncols=True, mininterval=2.0,
                    smoothing=0.05, desc=cfg["task"])
    t_start, step_start = time.time(), counters["step"]
    # Seconds (this process) waiting for collector batches and in gradient steps + weight sync, for the logs.
    timing = {"collect": 0.0, "learn": 0.0}
    next_ckpt = (counters["step"] // cfg["checkpoint_every"] + 1) * cfg["checkpoint_every"]
    every_eval = cfg["eval_every"]
    next_eval = (counters["step"] // every_eval + 1) * every_eval if every_eval else None
    utd = float(cfg["utd_ratio"])
    try:
        with _StopFlag() as stop:
            batches = iter(collector)
            while True:
                t0 = time.perf_counter()
                batch = next(batches, None)
                timing["collect"] += time.perf_counter() - t0
                if batch is None:
                    break
                batch = batch.reshape(-1)
                n = batch.numel()
                counters["step"] += n
                counters["batches"] += 1
                rb.extend(batch.select(*agent_lib.REPLAY_KEYS))
                for row in episode_rows(batch):
                    counters["episodes"] += 1
                    stats["last_episode"] = row
                    log.log("episode", counters["step"], updates=counters["updates"],
                            episodes=counters["episodes"], **row)
                # SB3 trains after every step once num_timesteps > learning_starts: utd gradient steps per step.
                n_updates = int(round(max(0, counters["step"] - learning_starts) * utd)) - counters["updates"]
                if n_updates > 0:
                    t0 = time.perf_counter()
                    outs = [update(rb.sample()) for _ in range(n_updates)]
                    counters["updates"] += n_updates
                    collector.update_policy_weights_()
                    timing["learn"] += time.perf_counter() - t0
                    mean = {k: float(torch.stack([o[k] for o in outs]).mean())
                            for k in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")}
                    stats["last_losses"] = mean
                    elapsed = time.time() - t_start
                    log.log("update", counters["step"], updates=counters["updates"], episodes=counters["episodes"],
                            steps_per_s=(counters["step"] - step_start) / max(elapsed, 1e-9), buffer_size=len(rb),
                            time_collect=timing["collect"], time_learn=timing["learn"],
                            learner_share=timing["learn"] / max(elapsed, 1e-9), **mean)
                if pbar is not None:
                    pbar.update(n)
                    ep = stats["last_episode"]
                    postfix = {"ret": f"{ep.get('return', float('nan')):.2f}",
                               "dist": f"{ep.get('distance', float('nan')):.2f}",
                               "CoT": f"{ep.get('cost_of_transport', float('nan')):.2f}"}
                    if stats["last_losses"]:
                        postfix["alpha"] = f"{stats['last_losses']['alpha']:.3f}"
                    pbar.set_postfix(postfix, refresh=False)
                finished = counters["step"] >= total_steps
                if next_eval is not None and counters["step"] >= next_eval and not finished:
                    run_eval()
                    next_eval = (counters["step"] // every_eval + 1) * every_eval
                if counters["step"] >= next_ckpt or finished or stop.requested:
                    checkpoint()
                    next_ckpt = (counters["step"] // cfg["checkpoint_every"] + 1) * cfg["checkpoint_every"]
                if finished or stop.requested:
                    break
    finally:
        collector.shutdown()
        if pbar is not None:
            pbar.close()
    if stop.requested:
        print(f"stopped by signal at step {counters['step']}; checkpoint written, continue with --resume",
              flush=True)
        log.close()
        return {**counters, "last_eval": stats["last_eval"], "stopped": True}
    result = run_eval()
    checkpoint()  # again, so the checkpoint's stats hold the final evaluation
    log.close()
    eval_env.close()
    print(f"done: {counters['step']} steps, {counters['updates']} updates, {counters['episodes']} episodes; final "
          f"eval return {result.get('return', float('nan')):.3f}, distance {result.get('distance', float('nan')):.3f} "
          f"m, CoT {result.get('cost_of_transport', float('nan')):.3f}; outputs in {logdir}", flush=True)
    return {**counters, "last_eval": result}


def main(argv):
    if len(argv) > 1:
        raise app.UsageError(f"unexpected arguments: {' '.join(argv[1:])}")
    try:
        train(config_from_flags())
    except (TrainError, FileNotFoundError) as e:
        print(f"laelaps_dmc.train: error: {e}", file=sys.stderr, flush=True)
        sys.exit(2)


if __name__ == "__main__":
    app.run(main)
