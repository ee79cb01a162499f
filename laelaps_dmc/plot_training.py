"""Learning curve of a training run: episode return, distance and cost of transport against agent steps.

    MUJOCO_GL=egl python -m laelaps_dmc.plot_training runs/trot_energy_sac            # -> <logdir>/learning_curve.png
    python -m laelaps_dmc.plot_training runs/trot_energy_sac --out docs/trot_energy_sac_curve.png --window 20

LOGDIR (the one positional argument) is a `laelaps_dmc.train --logdir`, or its metrics.csv. Its columns come from
the metric schema (`laelaps_dmc.env.metrics.EPISODE_KEYS`: return, steps, distance, cost_of_transport, ...); files of
older runs with `length` instead of `steps` read the same. Training episodes (stochastic policy) are drawn as faint
points with a rolling mean (CoT: median) over `--window` episodes, deterministic evaluations as markers. CoT is only
defined for episodes that moved forward (a blank cell otherwise); the others are left out of its panel (their count
is in the legend).
"""

from __future__ import annotations

import csv
import math
import os
from typing import Dict, List, Optional

import numpy as np
from absl import flags

from laelaps_dmc import cli
from laelaps_dmc.env import metrics as metrics_lib
from laelaps_dmc.learning.run_log import METRICS_FILE, RENAMED_COLUMNS

COT = "cost_of_transport"


def metrics_path(path: str) -> str:
    """`path` itself (a metrics.csv) or `<path>/metrics.csv`; FileNotFoundError naming what is missing."""
    if os.path.isdir(path):
        csv_path = os.path.join(path, METRICS_FILE)
        if not os.path.isfile(csv_path):
            raise FileNotFoundError(f"{path}: no {METRICS_FILE} in this directory; expected a laelaps_dmc.train "
                                    f"--logdir or its {METRICS_FILE}")
        return csv_path
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such directory or file; expected a laelaps_dmc.train --logdir or its "
                                f"{METRICS_FILE}")
    return path


def _number(key: str, text: Optional[str]) -> float:
    """A cell as a float; NaN where blank or not a number, and for an undefined CoT (blank, or the task's -1)."""
    try:
        value = float(text) if text not in ("", None) else math.nan
    except ValueError:
        return math.nan
    if key == COT and not value >= 0:  # COT_UNDEFINED (-1) or NaN: no forward motion
        return math.nan
    return value


def read_metrics(path: str) -> Dict[str, List[dict]]:
    """metrics.csv rows grouped by kind, numbers as floats (NaN where blank); `length` is read as `steps`."""
    path = metrics_path(path)
    out: Dict[str, List[dict]] = {}
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if not reader.fieldnames or "kind" not in reader.fieldnames or "step" not in reader.fieldnames:
            raise ValueError(f"{path}: not a training metrics file (expected columns 'kind' and 'step', "
                             f"found {reader.fieldnames})")
        for row in reader:
            parsed = {"kind": row["kind"]}
            for k, v in row.items():
                if k is None or k == "kind":  # None: cells beyond the header
                    continue
                parsed[RENAMED_COLUMNS.get(k, k)] = _number(RENAMED_COLUMNS.get(k, k), v)
            out.setdefault(row["kind"], []).append(parsed)
    return out


def _value(row: dict, key: str) -> float:
    return row.get(key, math.nan)


def rolling(values, window: int, stat=np.mean):
    """Trailing `stat` (mean) over the finite values among the last `window` entries (NaN where none)."""
    values = np.asarray(values, float)
    out = np.full(len(values), np.nan)
    for i in range(len(values)):
        chunk = values[max(0, i - window + 1): i + 1]
        chunk = chunk[np.isfinite(chunk)]
        if len(chunk):
            out[i] = stat(chunk)
    return out


def summary(rows: Dict[str, List[dict]], last: int = 20) -> dict:
    """Numbers for a report: agent steps and episodes so far, the last and the best evaluation, and means over the
    last `last` training episodes (CoT over those that have one; NaN where none has)."""
    episodes, evals = rows.get("episode", []), rows.get("eval", [])
    tail = episodes[-last:]
    res = {"steps": max((r["step"] for r in episodes), default=0), "episodes": len(episodes)}
    if tail:
        for k in ("return", "distance", COT, "success", "fallen", "steps"):
            vals = [_value(r, k) for r in tail if math.isfinite(_value(r, k))]
            res[f"train_last{last}_{k}"] = float(np.mean(vals)) if vals else math.nan
    if evals:
        res["last_eval"] = {k: _value(evals[-1], k) for k in ("step", "return", "distance", COT, "energy_total",
                                                               "success", "steps")}
        best = max(evals, key=lambda r: _value(r, "return") if math.isfinite(_value(r, "return")) else -math.inf)
        res["best_eval"] = {k: _value(best, k) for k in ("step", "return", "distance", COT, "success")}
    return res


def plot(logdir: str, out: Optional[str] = None, window: int = 20, title: Optional[str] = None) -> str:
    """Draws the curve of `logdir` (or its metrics.csv) into `out` (default <logdir>/learning_curve.png); returns
    the PNG path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_metrics(logdir)
    episodes, evals = rows.get("episode", []), rows.get("eval", [])
    if not episodes:
        raise ValueError(f"{logdir}: {METRICS_FILE} has no episode rows yet")
    step = np.array([r["step"] for r in episodes])
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    units = {m.name: m.unit for m in metrics_lib.EPISODE_METRICS}
    panels = (("return", "episode return"), ("distance", f"episode distance [{units['distance']}]"),
              (COT, "cost of transport"))
    for ax, (key, label) in zip(axes, panels):
        y = np.array([_value(r, key) for r in episodes])
        finite = np.isfinite(y)
        ax.plot(step[finite], y[finite], ".", ms=2, alpha=0.25, color="tab:blue", label="training episodes")
        # CoT: a median, since a short forward distance makes single episodes' CoT explode
        stat, name = (np.median, "median") if key == COT else (np.mean, "mean")
        ax.plot(step, rolling(y, window, stat), color="tab:blue", lw=1.5, label=f"rolling {name} ({window} episodes)")
        if evals:
            es = np.array([r["step"] for r in evals])
            ey = np.array([_value(r, key) for r in evals])
            ok = np.isfinite(ey)
            ax.plot(es[ok], ey[ok], "o-", color="tab:red", ms=4, lw=1, label="deterministic evaluation")
        if key == COT:
            if finite.any():  # a log axis needs positive data
                ax.set_yscale("log")
            ax.plot([], [], " ", label=f"{int((~finite).sum())} episodes without forward motion (no CoT)")
        for i, r in enumerate(rows.get("resume", [])):  # where a killed / extended run was resumed
            ax.axvline(r["step"], color="gray", ls="--", lw=0.8, label="resumed" if i == 0 else None)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("agent steps")
    axes[0].set_title(title or os.path.basename(os.path.normpath(logdir)))
    fig.tight_layout()
    out = out or os.path.join(logdir if os.path.isdir(logdir) else os.path.dirname(logdir), "learning_curve.png")
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


# --------------------------------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------------------------------
def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    flags.DEFINE_string("out", None, "PNG path (default <logdir>/learning_curve.png)", flag_values=fv)
    flags.DEFINE_integer("window", 20, "rolling-mean window [episodes]", flag_values=fv)
    flags.DEFINE_string("title", None, "plot title (default: the logdir's name)", flag_values=fv)


def run(f, logdir: Optional[str] = None) -> int:
    """The tool on parsed flag values `f` and the positional LOGDIR."""
    if not logdir:
        raise cli.FlagError("no LOGDIR given: expected a laelaps_dmc.train --logdir or its metrics.csv")
    cli.check(f.window >= 1, "window", f.window, "an integer >= 1")
    metrics_path(logdir)  # a missing run is refused before matplotlib is imported
    path = plot(logdir, f.out and cli.output_file("out", f.out), f.window, f.title)
    print(f"wrote {path}")
    for k, v in summary(read_metrics(logdir)).items():
        print(f"  {k}: {v}")
    return 0


if __name__ == "__main__":
    cli.run_tool(define_flags, run, positional=1)
