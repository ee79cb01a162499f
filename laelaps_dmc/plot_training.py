"""Learning curve of a training run: episode return, distance and cost of transport against agent steps.

    MUJOCO_GL=egl python -m laelaps_dmc.plot_training runs/trot_energy_sac            # -> <logdir>/learning_curve.png
    python -m laelaps_dmc.plot_training runs/trot_energy_sac --out docs/trot_energy_sac_curve.png --window 20

Reads `metrics.csv` written by `laelaps_dmc.train`: training episodes (stochastic policy) as faint points with a
rolling mean (CoT: median) over `--window` episodes, deterministic evaluations as markers. CoT is only defined for episodes that
moved forward; the others are left out of its panel (their count is in the legend).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
from typing import Dict, List, Optional

import numpy as np


def read_metrics(path: str) -> Dict[str, List[dict]]:
    """metrics.csv rows grouped by kind, numbers as floats (NaN where blank)."""
    if os.path.isdir(path):
        path = os.path.join(path, "metrics.csv")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no metrics file at {path}")
    out: Dict[str, List[dict]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            parsed = {}
            for k, v in row.items():
                if k == "kind":
                    parsed[k] = v
                    continue
                try:
                    parsed[k] = float(v) if v not in ("", None) else math.nan
                except ValueError:
                    parsed[k] = math.nan
            out.setdefault(row["kind"], []).append(parsed)
    return out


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
    """Numbers for a report: last evaluation, best evaluation, means over the last `last` training episodes."""
    episodes, evals = rows.get("episode", []), rows.get("eval", [])
    tail = episodes[-last:]
    res = {"steps": max((r["step"] for r in episodes), default=0), "episodes": len(episodes)}
    if tail:
        for k in ("return", "distance", "cost_of_transport", "success", "fallen", "steps"):
            vals = [r[k] for r in tail if math.isfinite(r[k])]
            res[f"train_last{last}_{k}"] = float(np.mean(vals)) if vals else math.nan
    if evals:
        res["last_eval"] = {k: evals[-1][k] for k in ("step", "return", "distance", "cost_of_transport",
                                                      "energy_total", "success", "steps")}
        best = max(evals, key=lambda r: r["return"] if math.isfinite(r["return"]) else -math.inf)
        res["best_eval"] = {k: best[k] for k in ("step", "return", "distance", "cost_of_transport", "success")}
    return res


def plot(logdir: str, out: Optional[str] = None, window: int = 20, title: Optional[str] = None) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_metrics(logdir)
    episodes, evals = rows.get("episode", []), rows.get("eval", [])
    if not episodes:
        raise ValueError(f"{logdir}: metrics.csv has no episode rows yet")
    step = np.array([r["step"] for r in episodes])
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    panels = (("return", "episode return"), ("distance", "episode distance [m]"),
              ("cost_of_transport", "cost of transport"))
    for ax, (key, label) in zip(axes, panels):
        y = np.array([r[key] for r in episodes])
        finite = np.isfinite(y)
        ax.plot(step[finite], y[finite], ".", ms=2, alpha=0.25, color="tab:blue", label="training episodes")
        # CoT: a median, since a short forward distance makes single episodes' CoT explode
        stat, name = (np.median, "median") if key == "cost_of_transport" else (np.mean, "mean")
        ax.plot(step, rolling(y, window, stat), color="tab:blue", lw=1.5, label=f"rolling {name} ({window} episodes)")
        if evals:
            es = np.array([r["step"] for r in evals])
            ey = np.array([r[key] for r in evals])
            ok = np.isfinite(ey)
            ax.plot(es[ok], ey[ok], "o-", color="tab:red", ms=4, lw=1, label="deterministic evaluation")
        if key == "cost_of_transport":
            ax.set_yscale("log")
            n_nan = int((~finite).sum())
            ax.plot([], [], " ", label=f"{n_nan} episodes without forward motion (no CoT)")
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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("logdir", help="a laelaps_dmc.train --logdir (or its metrics.csv)")
    parser.add_argument("--out", default=None, help="PNG path (default <logdir>/learning_curve.png)")
    parser.add_argument("--window", type=int, default=20, help="rolling-mean window in episodes")
    parser.add_argument("--title", default=None)
    args = parser.parse_args(argv)
    path = plot(args.logdir, args.out, args.window, args.title)
    print(f"wrote {path}")
    rows = read_metrics(args.logdir)
    for k, v in summary(rows).items():
        print(f"  {k}: {v}")


if __name__ == "__main__":
    main()
