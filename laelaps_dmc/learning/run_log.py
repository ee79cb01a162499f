"""The training run's log: `metrics.csv` (columns from the metric schema) and optional TensorBoard scalars.

One row per finished training episode (kind=episode: `metrics.EPISODE_KEYS`, plus `terminated`), per block of
gradient steps (kind=update: the learner's `LOG_KEYS` and the loop's timings), per evaluation (kind=eval: the means
of `metrics.EPISODE_KEYS` over its episodes), per resume (kind=resume) and where --torque_limit_termination_start
turns the torque-limit termination on (kind=cat_start). A blank cell is a value the row kind does
not have, or an undefined CoT (the robot did not move forward).
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch

from laelaps_dmc.env import metrics as metrics_lib
from laelaps_dmc.learning.checkpoints import atomic_write_bytes

METRICS_FILE = "metrics.csv"
#: Columns of every row kind, before the episode and learner columns.
BASE_COLUMNS = ("kind", "step", "updates", "episodes", "wall_time")
#: Columns of the update rows written by the training loop itself.
LOOP_COLUMNS = ("steps_per_s", "buffer_size", "episodes_in_eval", "train_seconds", "time_collect", "time_learn",
                "learner_share")
#: Column renames of older metrics.csv files (read on resume).
RENAMED_COLUMNS = {"length": "steps"}


def csv_columns(learner_keys: Sequence[str]) -> tuple:
    return BASE_COLUMNS + metrics_lib.EPISODE_KEYS + ("terminated",) + tuple(learner_keys) + LOOP_COLUMNS


def _scalar(x) -> float:
    return float(x.item() if hasattr(x, "item") else x)


def episode_records(batch) -> List[dict]:
    """The episode record (`metrics.episode_record`) of each episode that ends in a flat collector batch."""
    done = batch["next", "done"].reshape(-1)
    rows = []
    for i in torch.nonzero(done).flatten().tolist():
        nxt = batch[i]["next"]
        task_metrics = {k: _scalar(v) for k, v in nxt["metrics"].items()}
        record = metrics_lib.episode_record(task_metrics, _scalar(nxt["episode_reward"]),
                                            int(nxt["step_count"].item()))
        record["terminated"] = int(bool(nxt["terminated"].item()))
        rows.append(record)
    return rows


def last_episode_value(batch, metric: str):
    """The task metric `metric` at the end of the last episode that ends in a flat batch (None: no such episode or
    the task has no such metric)."""
    if ("next", "metrics", metric) not in batch.keys(True):
        return None
    done = torch.nonzero(batch["next", "done"].reshape(-1)).flatten()
    if not len(done):
        return None
    return _scalar(batch["next", "metrics", metric].reshape(-1)[int(done[-1])])


def mean_record(rows: List[dict]) -> Dict[str, float]:
    """Per key, the mean over the rows where the value is defined (an undefined CoT is left out)."""
    out = {}
    for key in rows[0] if rows else ():
        values = [float(r[key]) for r in rows if r[key] is not None]
        values = [v for v in values if math.isfinite(v)]
        if values:
            out[key] = float(np.mean(values))
    return out


class MetricsLog:
    """metrics.csv with fixed columns and optional TensorBoard scalars (when `tensorboard` is installed)."""

    def __init__(self, logdir, columns: Sequence[str], resume_step: Optional[int] = None):
        self.path = os.path.join(logdir, METRICS_FILE)
        self.columns = tuple(columns)
        if resume_step is not None and os.path.exists(self.path):
            self._truncate_after(resume_step)
        new = not os.path.exists(self.path) or os.path.getsize(self.path) == 0
        self._file = open(self.path, "a", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns, extrasaction="ignore")
        if new:
            self._writer.writeheader()
            self._file.flush()
        try:
            from torch.utils.tensorboard import SummaryWriter  # needs the `tensorboard` package
            self.tensorboard = SummaryWriter(log_dir=logdir)
        except ImportError:
            self.tensorboard = None

    def _truncate_after(self, step):
        """Drops rows logged after the checkpoint (the resumed run repeats them) and renames old columns."""
        with open(self.path, newline="") as f:
            text = f.read()
        if text and not text.endswith("\n"):  # a row cut short by the kill: drop it
            text = text[: text.rfind("\n") + 1]
        rows = [{RENAMED_COLUMNS.get(k, k): v for k, v in r.items()} for r in csv.DictReader(text.splitlines())]
        keep = [r for r in rows if r.get("step") not in (None, "") and int(float(r["step"])) <= step]
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=self.columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(keep)
        atomic_write_bytes(self.path, lambda f: f.write(buffer.getvalue().encode()))

    def log(self, kind: str, step: int, **values):
        row = {"kind": kind, "step": int(step), "wall_time": f"{time.time():.3f}"}
        for k, v in values.items():
            if v is None:
                continue
            row[k] = f"{v:.6g}" if isinstance(v, float) else (int(v) if isinstance(v, bool) else v)
        self._writer.writerow(row)
        self._file.flush()
        if self.tensorboard is not None:
            for k, v in values.items():
                if isinstance(v, (int, float)) and k not in ("updates", "episodes"):
                    self.tensorboard.add_scalar(f"{kind}/{k}", float(v), step)  # flags as 0/1: success-rate curves

    def close(self):
        self._file.close()
        if self.tensorboard is not None:
            self.tensorboard.close()
