"""Kill-safe files of a training run: atomic writes, checkpoints, RNG states and the memory-mapped replay buffer.

Every file is written to a temporary name in the same directory, fsynced and renamed, so a kill at any moment
leaves either the old or the new file. The replay buffer's rows live memory-mapped under the run's logdir; a
checkpoint stores the buffer's bookkeeping plus an undo log of the rows the next writes will overwrite, so a resume
restores exactly the checkpoint's buffer (`replay_state`, `restore_replay`).

Checkpoint format (a dict of tensors and plain data, `torch.load(..., weights_only=True)`):
    format "laelaps_dmc.sac_checkpoint", version 1 or 2, task, obs_dim, action_dim, config, counters, stats,
    learner (version 2: the learner's `state_dict`; version 1 kept "loss" and "optimizers" at the top level),
    rng {torch, numpy, python}, replay {len, capacity, cursor, write_count, undo_index, undo, keys}
"""

from __future__ import annotations

import json
import os
import random
from typing import Any, Dict, Optional

import numpy as np
import torch

CHECKPOINT_FORMAT = "laelaps_dmc.sac_checkpoint"
#: 2: the learner's state under "learner"; 1 (before the learner interface) is still read.
CHECKPOINT_VERSION = 2
READABLE_VERSIONS = (1, 2)


class CheckpointError(ValueError):
    """A missing, truncated, foreign or mismatched checkpoint or logdir file; reported as one clear line."""


def read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise CheckpointError(f"cannot read {path}: {e}") from None


def atomic_write_bytes(path, write_fn):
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
    fsync_dir(os.path.dirname(os.path.abspath(path)))


def fsync_dir(path):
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


def write_json(path, data):
    """Strict JSON (no NaN / Infinity), written atomically."""
    atomic_write_bytes(path, lambda f: f.write(json.dumps(data, indent=2, sort_keys=True, allow_nan=False).encode()))


def rng_state() -> Dict[str, Any]:
    """The torch, numpy and python global RNG states as tensors and plain data."""
    name, keys, pos, has_gauss, cached = np.random.get_state()
    version, internal, gauss = random.getstate()
    return {"torch": torch.get_rng_state(),
            "numpy": {"name": name, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                      "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
            "python": {"version": version, "internal": list(internal), "gauss": gauss}}


def set_rng_state(state: Dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    s = state["numpy"]
    np.random.set_state((s["name"], s["keys"].numpy().astype(np.uint32), s["pos"], s["has_gauss"],
                         s["cached_gaussian"]))
    s = state["python"]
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
        raise CheckpointError(f"checkpoint replay buffer has capacity {state['capacity']}, the run {storage.max_size}")
    if state["len"] > 0:
        try:
            data = TensorDict.load_memmap(scratch_dir)
        except Exception as e:
            raise CheckpointError(f"cannot open the replay buffer files in {scratch_dir} that the checkpoint refers to "
                             f"({type(e).__name__}: {e}); if they are gone, add --resume_without_replay to go on "
                             "with an empty buffer") from None
        if data.batch_size[:1] != torch.Size([state["capacity"]]) or sorted(_flat_keys(data)) != list(state["keys"]):
            raise CheckpointError(f"the replay buffer files in {scratch_dir} do not match the checkpoint (shape "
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
    atomic_write_bytes(path, lambda f: torch.save(data, f))


def load_checkpoint(path) -> Dict[str, Any]:
    """torch.load(weights_only=True) with clear errors for missing, truncated, foreign or too new files."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise CheckpointError(f"checkpoint {path} is corrupt or truncated ({type(e).__name__}: {str(e)[:200]}); "
                              "restore it from a copy or start a new run in another --logdir") from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a laelaps_dmc training checkpoint")
    version = int(data.get("version", -1))
    if version not in READABLE_VERSIONS:
        raise CheckpointError(f"checkpoint {path} has version {data.get('version')}; this laelaps_dmc reads "
                              f"versions {list(READABLE_VERSIONS)}")
    if version == 1:  # the learner's state sat at the top level
        data["learner"] = {"loss": data.pop("loss"), "optimizers": data.pop("optimizers")}
    return data


def check_checkpoint(data, path, *, task, obs_dim=None, action_dim=None):
    if data["task"] != task:
        raise CheckpointError(f"checkpoint {path} is for task {data['task']!r}, not {task!r}")
    if obs_dim is not None and int(data["obs_dim"]) != int(obs_dim):
        raise CheckpointError(f"checkpoint {path} has observation size {data['obs_dim']}, the environment {obs_dim}")
    if action_dim is not None and int(data["action_dim"]) != int(action_dim):
        raise CheckpointError(f"checkpoint {path} has action size {data['action_dim']}, the environment {action_dim}")
