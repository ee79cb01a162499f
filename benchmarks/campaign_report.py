"""The campaign's results: agents/results.csv, the shipped agent of every reward variant, and the figures and tables
of docs/results.md, from the directories of `python -m laelaps_dmc.sweep` runs.

    python benchmarks/campaign_report.py --variants $HOME/campaign/variants --paper $HOME/campaign/paper \
        --w_en $HOME/campaign/w_en --ship

* `--variants DIR`: the sweep of the four reward variants over seeds (campaign part a). Its rows give Fig. 8b (the
  CoT per variant: the mean over seeds with a 95 % bootstrap interval over the seeds' means), and with `--ship` the
  median seed of each variant (by final-evaluation CoT) that has `--min_seeds` (3) finished seeds is copied to
  `agents/<task>/`: policy.pt, config.json, metrics.csv, learning_curve.png, the trial's 10-episode evaluation
  (evaluation.json, report.md, evaluation.png) and a README naming its provenance.
* `--paper DIR`: the paper's SAC on trot and trot_energy (part b); its rows go into the tables beside the variants.
* `--w_en DIR`: trot_energy over w_en values and seeds (part c): the CoT-speed front (CoT, speed and success
  against w_en; the variants sweep's trot_energy rows join it when they share its algorithm and preset).
* `--keep_best DIR`: trot_energy with the kept best actor scored (benchmarks/keep_best.sh); a table of its runs.
* `--held DIR[,DIR...]`: the learner held near the tuned gait (`--prior_weight`, the kept best actor;
  benchmarks/prior_weight.sh), one or more sweep directories. With `--ship` and `--min_seeds` seeds at the paper's
  w_en, its median trot_energy run is shipped as `agents/trot_energy/` instead of the variants' (the campaign asks its
  target of the shipped trot_energy agent); the agent's README names the learner and its retrain flags.
* `--from_scratch DIR[,DIR...]`: the four reward variants learned from a random actor with the from_scratch preset
  (`benchmarks/from_scratch_variants.sh`, issue 25); `--from_scratch_paper DIR`: the paper's exact SAC from scratch
  on trot and trot_energy (the same script with PAPER=1). Their section is the from-scratch Fig. 8b (the CoT per
  variant over seeds, each run's convergence: its evaluation return flat over the last 20 % of its steps and every
  goal reached in those evaluations, or stopped at its cap) and the paper's question answered: the energy term's
  relative change of the CoT, trot_energy against trot over the seeds with a bootstrap interval, beside the
  paper's -37 % (1.89 against 3.01) and the tuned constant gait.
* Every row of every sweep goes into `agents/results.csv`: the sweep's columns plus `campaign` (variants, paper, w_en,
  keep_best or held), `eval_return_trend_last20` and `converged` (below). `--output DIR` (docs/results) gets
  fig8b_cot.png, w_en_front.png, trot_vs_trot_energy.png (paper Figs. 5-7 from a fresh evaluation of the shipped
  trot and trot_energy agents and the tuned gait on trot_energy) and tables.md, which docs/results.md quotes. The runs table says for each run whether its evaluation return was
  flat over the last 20 % of its steps (`convergence`), and a last table sets each run's first evaluation against
  its last 20 % (what training changed). Rows of a campaign not given in this call are kept from the existing
  `--results_csv`, so a report over one part (e.g. `--from_scratch` alone) adds its rows without dropping the rest.

Undefined values (a CoT when no episode moved forward) stay blank in the CSV and `n/a` in the tables, never NaN.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import sys
from typing import Dict, List, Optional, Sequence

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from laelaps_dmc.learning import checkpoints  # noqa: E402
from laelaps_dmc import evaluate, plot_training, statistics, sweep, train
from laelaps_dmc.env import rewards

#: The paper's reward variants (section 4, Fig. 8b) in the order of the figure.
VARIANTS = ("trot", "trot_energy", "trot_mech_energy", "trot_joint_accel")
#: The CoT the paper reports in section 4 (only these two are given as numbers; Fig. 8b draws the other two).
PAPER_COT = {"trot": 3.01, "trot_energy": 1.89}
TUNED_GAIT = os.path.join(ROOT, "agents", "tuned_gait", "gait.json")
CAMPAIGN_COLUMN = "campaign"
#: The paper's energy weight w_en [m/J] (section 3.2, Table 2): the default of the reward weights.
PAPER_W_EN = rewards.RewardWeights().w_en


#: Train flags of a sweep's --run_kwargs that change what a run learns or which actor it keeps; they name the
#: run's group and go into the shipped agent's retrain command (the evaluation cadence flags do not).
LEARNING_FLAGS = ("prior_weight", "keep_best")


def sweep_flags(logdir: str) -> Dict:
    """The LEARNING_FLAGS among the sweep's --run_kwargs (sweep.json), e.g. {"prior_weight": 0.4}."""
    spec = checkpoints.read_json(os.path.join(logdir, sweep.SWEEP_FILE)) or {}
    run_kwargs = spec.get("run_kwargs") or {}
    if isinstance(run_kwargs, str):
        run_kwargs = json.loads(run_kwargs)
    return {k: run_kwargs[k] for k in LEARNING_FLAGS if k in run_kwargs}


def read_rows(logdir: str, campaign: str) -> List[Dict]:
    """The evaluated trials of one sweep directory (sweep.collect_rows), each with its campaign label, path and the
    sweep's learning flags."""
    if not os.path.isdir(os.path.join(logdir, sweep.TRIALS_DIR)):
        raise FileNotFoundError(f"{logdir} is not a sweep directory (no {sweep.TRIALS_DIR}/ in it)")
    rows = sweep.collect_rows(logdir)
    flags = sweep_flags(logdir)
    for row in rows:
        row[CAMPAIGN_COLUMN] = campaign
        row["trial_dir"] = os.path.join(logdir, sweep.TRIALS_DIR, row["trial"])
        row["convergence"] = convergence(row["trial_dir"])
        row["flags"] = flags
    return rows


def write_results_csv(path: str, rows: Sequence[Dict], campaigns: Optional[Sequence[str]] = None) -> None:
    """`rows` as the CSV at `path`, after the existing file's rows of every campaign not in `campaigns` (None: the
    rows' own campaigns), so that a report over some parts keeps the others' rows; written atomically."""
    columns = (CAMPAIGN_COLUMN,) + sweep.RESULT_COLUMNS + ("eval_return_trend_last20", "converged")
    given = set(campaigns if campaigns is not None else (r[CAMPAIGN_COLUMN] for r in rows))
    kept = []
    if os.path.exists(path):
        with open(path, newline="") as f:
            kept = [r for r in csv.DictReader(f) if r.get(CAMPAIGN_COLUMN) not in given]
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for row in kept:
            writer.writerow({k: row.get(k) or "" for k in columns})
        for row in rows:
            c = row.get("convergence") or {}
            cells = {**row, "eval_return_trend_last20": c.get("change"), "converged": c.get("converged")}
            writer.writerow({k: sweep._cell(cells.get(k)) for k in columns})
    os.replace(tmp, path)


#: The run counts as converged when the linear trend of its evaluation return over the last CONVERGED_WINDOW of its
#: steps changes the return by less than CONVERGED_TOLERANCE of the window's mean return ("the
#: evaluation reward flat over the last 20 % of the run").
CONVERGED_WINDOW, CONVERGED_TOLERANCE = 0.2, 0.1


def _evaluations(trial_dir: str) -> List[Dict]:
    """The run's eval rows of metrics.csv that have a finite return."""
    return [e for e in plot_training.read_metrics(trial_dir).get("eval", []) if np.isfinite(e.get("return", np.nan))]


def _last_window(evals: Sequence[Dict]) -> List[Dict]:
    """The evaluations in the last CONVERGED_WINDOW of the run's steps."""
    last = max(e["step"] for e in evals)
    return [e for e in evals if e["step"] >= (1.0 - CONVERGED_WINDOW) * last]


def convergence(trial_dir: str) -> Dict:
    """{"evaluations": n in the window, "change": the trend's change over the window / its mean return (None with
    fewer than 3 evaluations), "converged": bool or None, "every_goal": every evaluation of the window reached
    every goal} from the run's eval rows in metrics.csv."""
    evals = _evaluations(trial_dir)
    if not evals:
        return {"evaluations": 0, "change": None, "converged": None, "every_goal": None}
    window = _last_window(evals)
    # Every evaluation episode of the window reached the goal (the from-scratch criterion's second half).
    successes = [e.get("success", np.nan) for e in window]
    every_goal = bool(all(np.isfinite(successes)) and min(successes) >= 1.0)
    if len(window) < 3:
        return {"evaluations": len(window), "change": None, "converged": None, "every_goal": every_goal}
    x = np.array([e["step"] for e in window])
    y = np.array([e["return"] for e in window])
    slope = np.polyfit(x, y, 1)[0]
    change = float(slope * (x.max() - x.min()) / max(abs(y.mean()), 1e-9))
    return {"evaluations": len(window), "change": change, "converged": abs(change) < CONVERGED_TOLERANCE,
            "every_goal": every_goal}


def start_and_end(trial_dir: str) -> Optional[Dict]:
    """What training changed: the run's first evaluation (with an action prior and actor warm-up, the prior's own
    gait) against the mean of the evaluations in its last CONVERGED_WINDOW of steps, on the same fixed episodes.
    None without evaluations; a CoT mean skips evaluations whose CoT is undefined (None when all are)."""
    evals = _evaluations(trial_dir)
    if not evals:
        return None
    window = _last_window(evals)

    def means(rows):
        out = {}
        for key in ("cost_of_transport", "success", "return", "max_abs_yaw"):
            values = [r[key] for r in rows if np.isfinite(r.get(key, np.nan))]
            out[key] = float(np.mean(values)) if values else None
        return out

    return {"first_step": int(evals[0]["step"]), "first": means(evals[:1]),
            "end_evaluations": len(window), "end": means(window), "best": best_learned(trial_dir, evals)}


def best_learned(trial_dir: str, evals: Sequence[Dict]) -> Optional[Dict]:
    """The learned policy's best evaluation by `train --keep_best cost_of_transport` (the lowest CoT of those that
    reach every goal), among the evaluations after the actor's first update (`actor_warmup_updates` in the run's
    config.json; before it the evaluations score the action prior). None when no evaluation qualifies."""
    config_path = os.path.join(trial_dir, "config.json")
    config = checkpoints.read_json(config_path) if os.path.isfile(config_path) else {}
    warmup = config.get("learner", {}).get("actor_warmup_updates", 0)
    scored = [(train.evaluation_score(e, "cost_of_transport"), e) for e in evals
              if np.isfinite(e.get("updates", np.nan)) and e["updates"] > warmup]
    scored = [(score, e) for score, e in scored if score is not None]
    if not scored:
        return None
    best = max(scored, key=lambda se: se[0])[1]
    return {"step": int(best["step"]), "cost_of_transport": float(best["cost_of_transport"]),
            "return": float(best["return"]), "max_abs_yaw": float(best["max_abs_yaw"])}


def start_end_table(rows: Sequence[Dict]) -> str:
    """Per run: the first evaluation against the last 20 % of evaluations (5 fixed episodes each)."""
    lines = ["| campaign | task | algorithm | seed | w_en | first evaluation (step): CoT, reached, return, max abs yaw "
             "| last 20 % (evaluations): CoT, reached, return, max abs yaw | return change "
             "| best learned evaluation, every goal reached (step): CoT, return, max abs yaw |", "|" + "---|" * 9]

    def cells(d):
        f = lambda v, fmt: "n/a" if v is None else format(v, fmt)  # noqa: E731
        return (f"{f(d['cost_of_transport'], '.2f')}, {f(None if d['success'] is None else 100 * d['success'], '.0f')}"
                f" %, {f(d['return'], '.1f')}, {f(d['max_abs_yaw'], '.3f')}")

    for r in rows:
        se = start_and_end(r["trial_dir"])
        if se is None:
            continue
        w_en = "-" if r["w_en"] is None else format(r["w_en"], "g")
        a, b = se["first"]["return"], se["end"]["return"]
        change = "n/a" if a is None or b is None or abs(a) < 1e-9 else f"{100 * (b - a) / abs(a):+.1f} %"
        kept = se["best"]
        best = "none" if kept is None else \
            f"({kept['step']}) {kept['cost_of_transport']:.3f}, {kept['return']:.1f}, {kept['max_abs_yaw']:.3f}"
        lines.append(f"| {r[CAMPAIGN_COLUMN]} | {r['task']} | {group_label(r)} | {r['seed']} | {w_en} | "
                     f"({se['first_step']}) {cells(se['first'])} | ({se['end_evaluations']}) {cells(se['end'])} | "
                     f"{change} | {best} |")
    return "\n".join(lines)


def _converged_cell(row: Dict) -> str:
    c = row.get("convergence") or {}
    if c.get("change") is None:
        return f"n/a ({c.get('evaluations', 0)} evals)"
    return f"{'yes' if c['converged'] else 'no'} ({100 * c['change']:+.0f} %, {c['evaluations']} evals)"


def over_seeds(rows: Sequence[Dict], key: str) -> Dict:
    """Mean over the runs (seeds) of a final-evaluation metric, with the bootstrap interval of that mean."""
    return statistics.mean_interval([r[key] for r in rows])


def median_seed(rows: Sequence[Dict]) -> Dict:
    """The run whose final CoT is the median of the seeds' (the lower middle for an even count; an undefined CoT
    counts as the worst)."""
    ranked = sorted(rows, key=lambda r: (r["cost_of_transport"] is None, r["cost_of_transport"] or 0.0, r["seed"]))
    return ranked[(len(ranked) - 1) // 2]


def group_label(row: Dict) -> str:
    extras = ([f"preset {row['preset']}"] if row.get("preset") else []) + \
        [f"{k} {v}" for k, v in sorted((row.get("flags") or {}).items()) if k == "prior_weight"]
    return f"{row['algo']}" + (f" ({', '.join(extras)})" if extras else "")


# ----------------------------------------------------------------------------------------------------- shipping

def trial_task_kwargs(row: Dict) -> Dict:
    """The task arguments the trial trained and was evaluated with (its config.json), e.g. {"action_blend": 0.1}."""
    saved = checkpoints.read_json(os.path.join(row["trial_dir"], "config.json")) or {}
    return dict(saved.get("task_kwargs") or {})


def _task_kwargs_flag(task_kwargs: Dict) -> str:
    return f" --task_kwargs '{json.dumps(task_kwargs)}'" if task_kwargs else ""


def ship(row: Dict, agents_dir: str, protocol: Dict = None, name: Optional[str] = None,
         source: str = "agents/results.csv") -> str:
    """Copies one trial to agents/<name> (default: its task) with its evaluation, curve and README; returns the
    directory.

    `protocol` ({"episodes", "replicates"}) re-evaluates the shipped actor with the published protocol's seeds and
    perturbation (`evaluate.PUBLISHED`, by default its episode and replicate counts too), on the trial's task
    settings (its task_kwargs); None copies the trial's own evaluation (the sweep's protocol). `source` names where
    the README says the seeds' rows are."""
    name = name or row["task"]
    src, out = row["trial_dir"], os.path.join(agents_dir, name)
    task_kwargs = trial_task_kwargs(row)
    os.makedirs(out, exist_ok=True)
    # The actor the final evaluation scored: policy.pt, or best_policy.pt under `sweep --final_policy best`.
    shutil.copy2(os.path.join(src, row.get("policy") or "policy.pt"), os.path.join(out, "policy.pt"))
    for file in ("config.json", "metrics.csv"):
        shutil.copy2(os.path.join(src, file), os.path.join(out, file))
    plot_training.plot(out, os.path.join(out, "learning_curve.png"), title=f"{name}, {row['trial']}")
    with open(os.path.join(src, sweep.EVALUATION_FILE)) as f:
        data = json.load(f)
    if protocol is None:
        report = data["evaluation"]
        seeds = report["seeds"]
        command = (f"python -m laelaps_dmc.evaluate --task {row['task']} --policy agents/{name}/policy.pt "
                   f"--episodes {len(seeds)} --seed {seeds[0]} --replicates 1{_task_kwargs_flag(task_kwargs)} "
                   f"--output_dir agents/{name}")
    else:
        p = {**evaluate.PUBLISHED, **protocol}
        report = evaluate.evaluate(row["task"], os.path.join(out, "policy.pt"), p["episodes"], p["seed"],
                                   task_kwargs=task_kwargs, replicates=p["replicates"],
                                   perturbation=p["perturbation"], num_workers=2)
        extra = "".join(f" --{k} {p[k]}" for k in ("episodes", "replicates") if p[k] != evaluate.PUBLISHED[k])
        command = (f"python -m laelaps_dmc.evaluate --task {row['task']} --policy agents/{name}/policy.pt"
                   f"{extra}{_task_kwargs_flag(task_kwargs)} --output_dir agents/{name}")
    report["label"] = name
    with open(os.path.join(out, "evaluation.json"), "w") as f:
        f.write(evaluate.report_json([report]))
    evaluate.plot([report], os.path.join(out, "evaluation.png"))
    with open(os.path.join(out, "report.md"), "w") as f:
        f.write(evaluate.report_markdown([report], row["task"], command))
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write(_agent_readme(row, data, command, report, source))
    return out


def _agent_readme(row: Dict, data: Dict, command: str, report: Dict, source: str = "agents/results.csv") -> str:
    s, ci = report["summary"], report["ci95"]
    cot = statistics.format_interval({"mean": s["cost_of_transport"]["mean"], **ci["cost_of_transport"]})
    flags = row.get("flags") or {}
    kept = row.get("policy") == "best_policy.pt"
    actor = ("the trial's best_policy.pt, the actor of its lowest-CoT training evaluation that reached every goal "
             f"(`--keep_best {flags.get('keep_best', 'return')}`, step {_kept_step(row)})" if kept
             else "the trial's last actor")
    return (f"# {row['task']}: {group_label(row)}, seed {row['seed']}, {row['steps']} agent steps\n\n"
            f"The median seed (by final CoT) of the campaign's `{row['task']}` runs ({source}, campaign "
            f"`{row[CAMPAIGN_COLUMN]}`); trial `{row['trial']}`, trained for {row['train_seconds'] / 60:.0f} min "
            f"of wall-clock on the 2-core development machine.\n\n"
            f"* `policy.pt`: {actor}, deterministic (`laelaps_dmc.load_policy`); `config.json`: every training "
            f"setting; `metrics.csv`: its training log, drawn in `learning_curve.png`.\n"
            f"* `evaluation.json` / `report.md` / `evaluation.png`: the final evaluation: "
            f"{evaluate.protocol_text(report)} CoT {cot}, reached the goal in "
            f"{100 * s['success']['mean']:.0f} % of them, max |yaw| {s['max_abs_yaw']['mean']:.3f} rad. Reproduce "
            f"with `{command}`.\n"
            f"* Retrain with `{retrain_command(row)}` (the sweep ran the same configuration; see config.json).\n")


def retrain_command(row: Dict) -> str:
    """The train command of the row's run: its task, seed, algo, preset, w_en and sweep flags, plus every learner
    field in which the trial's config.json differs from what those give (a preset redefined since the run)."""
    from absl import flags as absl_flags
    from laelaps_dmc import config as config_lib
    argv = [f"--task={row['task']}", f"--seed={row['seed']}", f"--algo={row['algo']}"]
    argv += [f"--preset={row.get('preset') or 'paper'}"]  # a run without a preset ran the paper's SAC
    task_kwargs = trial_task_kwargs(row)
    if row.get("w_en") is not None:
        task_kwargs["w_en"] = row["w_en"]
    argv += [f"--task_kwargs={json.dumps(task_kwargs)}"] if task_kwargs else []
    argv += [f"--{k}={v}" for k, v in sorted((row.get("flags") or {}).items())]
    argv += [f"--total_steps={row['total_steps']}"]
    fv = absl_flags.FlagValues()
    train.define_flags(fv)
    fv(["train", *argv])
    requested = train.config_from_flags(fv)[0]
    saved = config_lib.load_run_config(checkpoints.read_json(os.path.join(row["trial_dir"], "config.json")))
    for field, value, _ in config_lib.differences(saved, requested, config_lib.LEARNER_FIELDS):
        if isinstance(value, str) and os.path.isabs(value) and value.startswith(ROOT + os.sep):
            value = os.path.relpath(value, ROOT)  # a file of this repository (an action prior), from its root
        argv.append(f"--{field}={','.join(map(str, value)) if isinstance(value, list) else value}")
    quote = lambda a: a.replace("=", " ", 1) if "{" not in a else a.split("=", 1)[0] + f" '{a.split('=', 1)[1]}'"  # noqa: E731
    return "python -m laelaps_dmc.train " + " ".join(quote(a) for a in argv)


def _kept_step(row: Dict) -> str:
    """The training step of the actor in the trial's best_policy.pt ("?" when the file does not say)."""
    import torch
    data = torch.load(os.path.join(row["trial_dir"], "best_policy.pt"), map_location="cpu", weights_only=True)
    return str((data.get("evaluation") or {}).get("step", data.get("step", "?")))


# ------------------------------------------------------------------------------------------------------ figures

def plot_fig8b(groups: Dict[str, List[Dict]], path: str, references: Dict[str, float]) -> None:
    """CoT per variant: seeds as dots, their mean with its interval, the paper's numbers and constant gaits."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, (task, rows) in enumerate(groups.items()):
        stats = over_seeds(rows, "cost_of_transport")
        cots = [r["cost_of_transport"] for r in rows if r["cost_of_transport"] is not None]
        ax.plot([i] * len(cots), cots, "o", color="tab:blue", alpha=0.5, ms=5)
        if stats["mean"] is not None:
            ax.errorbar([i + 0.15], [stats["mean"]], yerr=[[stats["mean"] - stats["low"]],
                                                           [stats["high"] - stats["mean"]]],
                        fmt="s", color="tab:blue", capsize=4, label="ours: mean over seeds, 95 % interval"
                        if i == 0 else None)
        if task in PAPER_COT:
            ax.plot([i + 0.3], [PAPER_COT[task]], "*", color="tab:red", ms=12,
                    label="paper (section 4)" if task == "trot" else None)
    for name, value in references.items():
        ax.axhline(value, ls="--", lw=1, color="gray" if "nominal" in name else "k", label=name)
    ax.set_xticks(range(len(groups)), list(groups))
    ax.set_ylabel("Cost of Transport (final evaluation)")
    ax.set_title("Fig. 8b: CoT per reward variant")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def w_en_groups(rows: Sequence[Dict]) -> Dict[float, List[Dict]]:
    out: Dict[float, List[Dict]] = {}
    for row in rows:
        out.setdefault(float(row["w_en"]), []).append(row)
    return dict(sorted(out.items()))


def plot_w_en_front(groups: Dict[float, List[Dict]], path: str, tuned: Optional[Dict] = None) -> None:
    """CoT, speed and success against w_en (symlog axis so that w_en = 0 shows), mean over seeds with intervals, and
    the front itself: each run's CoT against its speed, coloured by w_en."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 4, figsize=(18, 4))
    w = np.array(list(groups))
    positive = w[w > 0]
    for ax, key, label in zip(axes, ("cost_of_transport", "speed", "success"),
                              ("CoT", "speed [m/s]", "reached the goal")):
        stats = [over_seeds(rows, key) for rows in groups.values()]
        ok = [s["mean"] is not None for s in stats]
        m = np.array([s["mean"] for s, k in zip(stats, ok) if k])
        lo = np.array([s["low"] for s, k in zip(stats, ok) if k])
        hi = np.array([s["high"] for s, k in zip(stats, ok) if k])
        ax.errorbar(w[ok], m, yerr=[m - lo, hi - m], fmt="o-", capsize=4)
        for x, rows in groups.items():
            ys = [r[key] for r in rows if r[key] is not None]
            ax.plot([x] * len(ys), ys, ".", color="gray", alpha=0.6)
        if tuned is not None and key in tuned:
            ax.axhline(tuned[key], ls="--", color="k", lw=1, label="tuned constant gait")
            ax.legend(fontsize=8)
        ax.set_xscale("symlog", linthresh=float(positive.min()) if positive.size else 1e-4)
        ax.set_xlabel("w_en [m/J]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_title("the energy weight's CoT-speed front (trot_energy)")
    ax, cmap = axes[3], plt.get_cmap("viridis")
    for i, (x, rows) in enumerate(groups.items()):
        pts = [(r["speed"], r["cost_of_transport"]) for r in rows
               if r["speed"] is not None and r["cost_of_transport"] is not None]
        if pts:
            ax.plot(*zip(*pts), "o", color=cmap(i / max(len(groups) - 1, 1)), label=f"w_en {x:g}")
    if tuned is not None and tuned.get("speed") is not None:
        ax.plot([tuned["speed"]], [tuned["cost_of_transport"]], "k*", ms=12, label="tuned constant gait")
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel("CoT")
    ax.set_title("each run: CoT against speed")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------------- tables

def _interval(stats: Dict, digits: int = 2, percent: bool = False) -> str:
    return statistics.format_interval(stats, digits, percent)


def variants_table(groups: Dict[str, List[Dict]]) -> str:
    lines = ["| reward variant | runs (seeds) | algorithm | steps | CoT | reached the goal | speed (m/s) | "
             "max abs yaw (rad) | paper CoT |", "|" + "---|" * 9]
    for task, rows in groups.items():
        steps = sorted({int(r["steps"]) for r in rows})
        lines.append(f"| {task} | {_seeds_cell(rows)} | {group_label(rows[0])} | {'/'.join(map(str, steps))} | "
                     f"{_over_seeds_cells(rows)} | {PAPER_COT.get(task, '-')} |")
    return "\n".join(lines)


def _seeds_cell(rows: Sequence[Dict]) -> str:
    return f"{len(rows)} ({','.join(str(r['seed']) for r in rows)})"


def _over_seeds_cells(rows: Sequence[Dict]) -> str:
    """CoT | reached the goal | speed | max abs yaw: each the mean over the runs with its interval."""
    return (f"{_interval(over_seeds(rows, 'cost_of_transport'))} | {_interval(over_seeds(rows, 'success'), 0, True)} "
            f"| {_interval(over_seeds(rows, 'speed'), 3)} | {_interval(over_seeds(rows, 'max_abs_yaw'), 3)}")


def runs_table(rows: Sequence[Dict]) -> str:
    lines = ["| campaign | task | algorithm | seed | w_en | steps | minutes | CoT [95 % interval] | "
             "reached the goal | speed (m/s) | max abs yaw (rad) | eval return flat over the last 20 % |",
             "|" + "---|" * 12]
    for r in rows:
        cot = _interval({"mean": r["cost_of_transport"], "low": r["cost_of_transport_low"],
                         "high": r["cost_of_transport_high"]})
        w_en = "-" if r["w_en"] is None else format(r["w_en"], "g")
        lines.append(f"| {r[CAMPAIGN_COLUMN]} | {r['task']} | {group_label(r)} | {r['seed']} | {w_en} | "
                     f"{r['steps']} | {r['train_seconds'] / 60:.0f} | {cot} | {100 * r['success']:.0f} % | "
                     f"{r['speed']:.3f} | {r['max_abs_yaw']:.3f} | {_converged_cell(r)} |")
    return "\n".join(lines)


def w_en_table(groups: Dict[float, List[Dict]]) -> str:
    lines = ["| w_en (m/J) | runs | CoT | speed (m/s) | reached the goal | max abs yaw (rad) |", "|" + "---|" * 6]
    for w, rows in groups.items():
        lines.append(f"| {w:g} | {len(rows)} | {_interval(over_seeds(rows, 'cost_of_transport'))} | "
                     f"{_interval(over_seeds(rows, 'speed'), 3)} | {_interval(over_seeds(rows, 'success'), 0, True)} "
                     f"| {_interval(over_seeds(rows, 'max_abs_yaw'), 3)} |")
    return "\n".join(lines)


#: The paper's answer to "what does the energy term do" (section 4): trot_energy's CoT against trot's, 1.89 / 3.01.
PAPER_ENERGY_CHANGE = PAPER_COT["trot_energy"] / PAPER_COT["trot"] - 1.0


def _from_scratch_converged(row: Dict) -> str:
    """A run's from-scratch convergence: the return flat over the last 20 % of its steps and every goal reached in
    those evaluations; a run that is not both stopped at its cap (the minutes say which)."""
    c = row.get("convergence") or {}
    flat = c.get("converged")
    cell = "yes" if flat and c.get("every_goal") else "no, stopped at the cap"
    trend = "n/a" if c.get("change") is None else f"{100 * c['change']:+.0f} %"
    goals = "every goal" if c.get("every_goal") else "not every goal"
    return f"{cell} (trend {trend}, {goals}, {c.get('evaluations', 0)} evals)"


def from_scratch_table(groups: Dict[str, List[Dict]]) -> str:
    lines = ["| reward variant | runs (seeds) | minutes each | CoT over seeds | reached the goal | speed (m/s) | "
             "max abs yaw (rad) | converged runs | paper CoT |", "|" + "---|" * 9]
    for task, rows in groups.items():
        minutes = sorted({round(r["train_seconds"] / 60) for r in rows})
        converged = sum(bool((r.get("convergence") or {}).get("converged")
                             and (r.get("convergence") or {}).get("every_goal")) for r in rows)
        lines.append(f"| {task} | {_seeds_cell(rows)} | {'/'.join(map(str, minutes))} | {_over_seeds_cells(rows)} | "
                     f"{converged} of {len(rows)} | {PAPER_COT.get(task, '-')} |")
    return "\n".join(lines)


def energy_term_change(rows: Sequence[Dict]) -> Dict:
    """trot_energy's mean CoT over trot's, minus 1, with the interval over the two sets of seeds."""
    return statistics.relative_change_interval([r["cost_of_transport"] for r in rows if r["task"] == "trot"],
                                               [r["cost_of_transport"] for r in rows if r["task"] == "trot_energy"])


def from_scratch_section(rows: Sequence[Dict], paper_rows: Sequence[Dict], tuned: Dict) -> str:
    """The from-scratch Fig. 8b (the from_scratch preset's four variants, the paper's SAC beside them), each run's
    convergence, and the energy term's CoT change against the paper's."""
    out = ["## From scratch: the reward variants learned from a random actor (issue 25)\n",
           "Each run's final actor (`--final_policy best`: the lowest-CoT evaluation that reached every goal) on "
           "the unseen episodes at 5 kHz; a run converged when its evaluation return is flat over the last 20 % of "
           "its steps and every goal was reached in those evaluations, otherwise it stopped at its training cap.\n"]
    for title, part in (("The from_scratch preset (`benchmarks/from_scratch_variants.sh`)", rows),
                        ("The paper's SAC (`PAPER=1 benchmarks/from_scratch_variants.sh`)", paper_rows)):
        if not part:
            continue
        groups = {t: [r for r in part if r["task"] == t] for t in VARIANTS}
        groups = {t: g for t, g in groups.items() if g}
        out.append(f"### {title}\n\n" + from_scratch_table(groups) + "\n")
        change = energy_term_change(part)
        answer = ("n/a (needs runs of both trot and trot_energy)" if change["mean"] is None else
                  f"{_interval(change, 0, True)} ({change['n_reference']} trot and {change['n_treated']} "
                  "trot_energy seeds)")
        out.append(f"The energy term's change of the CoT, trot_energy against trot: **{answer}**; the paper: "
                   f"{100 * PAPER_ENERGY_CHANGE:.0f} % ({PAPER_COT['trot_energy']} against {PAPER_COT['trot']}); "
                   f"the tuned constant gait: CoT {tuned['cost_of_transport']:.2f}.\n")
        out.append("| task | seed | minutes | CoT [95 % interval] | reached the goal | max abs yaw (rad) | "
                   "converged |\n|" + "---|" * 7)
        for r in part:
            cot = _interval({"mean": r["cost_of_transport"], "low": r["cost_of_transport_low"],
                             "high": r["cost_of_transport_high"]})
            out.append(f"| {r['task']} | {r['seed']} | {r['train_seconds'] / 60:.0f} | {cot} | "
                       f"{100 * r['success']:.0f} % | {r['max_abs_yaw']:.3f} | {_from_scratch_converged(r)} |")
        out.append("")
    return "\n".join(out)


# --------------------------------------------------------------------------------------------------------- main

def tuned_gait_reference() -> Dict:
    """The tuned gait's evaluation (its gait.json, written by tune_gait): CoT and speed over its episodes."""
    with open(TUNED_GAIT) as f:
        data = json.load(f)
    episodes = data.get("episodes", [])
    return {"cost_of_transport": float(data["cost_of_transport"]),
            "speed": float(np.mean([e["speed"] for e in episodes])) if episodes else None,
            "success": float(np.mean([e["success"] for e in episodes])) if episodes else None}


def report(args) -> int:
    parts = [(label, d) for label, d in (("variants", args.variants), ("paper", args.paper), ("w_en", args.w_en),
                                         ("keep_best", args.keep_best), ("held", args.held),
                                         ("from_scratch", args.from_scratch),
                                         ("from_scratch_paper", args.from_scratch_paper)) if d]
    if not parts:
        raise SystemExit("give at least one of --variants, --paper, --w_en, --keep_best, --held, --from_scratch, "
                         "--from_scratch_paper (sweep directories)")
    # A part may span several sweep directories (comma-separated), e.g. a later seed run as a sweep of its own.
    rows_by_part = {label: [r for one in d.split(",") for r in read_rows(one, label)] for label, d in parts}
    all_rows = [r for label, _ in parts for r in rows_by_part[label]]
    # The held learner's trot_energy runs at the paper's w_en, when there are enough seeds, ship in place of the
    # variants' trot_energy: the CoT target is asked of the shipped trot_energy agent.
    held = [r for r in rows_by_part.get("held", []) if r["task"] == "trot_energy"
            and abs((PAPER_W_EN if r["w_en"] is None else r["w_en"]) - PAPER_W_EN) < 1e-12]  # None: the default
    os.makedirs(args.output, exist_ok=True)
    write_results_csv(args.results_csv, all_rows, [label for label, _ in parts])
    tuned = tuned_gait_reference()
    sections = [f"# Campaign tables (written by `python benchmarks/campaign_report.py`)\n\n"
                f"All runs: `{os.path.relpath(args.results_csv, ROOT)}` ({len(all_rows)} rows).\n"]
    if "variants" in rows_by_part:
        groups = {t: [r for r in rows_by_part["variants"] if r["task"] == t] for t in VARIANTS}
        groups = {t: rows for t, rows in groups.items() if rows}
        plot_fig8b(groups, os.path.join(args.output, "fig8b_cot.png"),
                   {f"tuned constant gait ({tuned['cost_of_transport']:.2f})": tuned["cost_of_transport"]})
        sections.append("## Fig. 8b: the reward variants\n\n" + variants_table(groups) +
                        "\n\n![Fig. 8b](fig8b_cot.png)\n")
        if args.ship:
            # A median needs the variant's every seed: a variant still training keeps its last shipped agent.
            ready = {t: rows for t, rows in groups.items() if len(rows) >= args.min_seeds}
            if len(held) >= args.min_seeds:
                ready["trot_energy"] = held
            medians = {t: median_seed(rows) for t, rows in ready.items()}
            protocol = None if args.ship_protocol == "trial" else {
                k: v for k, v in (("episodes", args.ship_episodes), ("replicates", args.ship_replicates)) if v}
            shipped = {t: ship(row, args.agents_dir, protocol) for t, row in medians.items()}
            sections.append("Shipped (median seed by CoT): " + (", ".join(
                f"`{os.path.relpath(p, ROOT)}` (seed {medians[t]['seed']})" for t, p in shipped.items())
                or "none") + "\n")
            waiting = [f"{t} ({len(rows)} of {args.min_seeds} seeds)" for t, rows in groups.items() if t not in ready]
            if waiting:
                sections.append("Not shipped yet: " + ", ".join(waiting) + "\n")
            compare = [t for t in ("trot", "trot_energy") if t in shipped]
            if compare:
                results = [evaluate.evaluate("trot_energy", os.path.join(shipped[t], "policy.pt"), args.episodes,
                                             args.seed, num_workers=args.num_workers, label=t) for t in compare]
                results.append(evaluate.evaluate("trot_energy", f"constant:{TUNED_GAIT}", args.episodes, args.seed,
                                                 num_workers=args.num_workers, label="tuned gait"))
                evaluate.plot(results, os.path.join(args.output, "trot_vs_trot_energy.png"))
                with open(os.path.join(args.output, "trot_vs_trot_energy.json"), "w") as f:
                    f.write(evaluate.report_json(results))
                sections.append(f"## Figs. 5-7: trot against trot_energy (and the tuned gait), {args.episodes} "
                                f"episodes on trot_energy, seeds {args.seed}-{args.seed + args.episodes - 1}\n\n"
                                + evaluate.markdown_table(results) + "\n\n![Figs. 5-7](trot_vs_trot_energy.png)\n")
    if "paper" in rows_by_part:
        sections.append("## The paper's SAC\n\n" + runs_table(rows_by_part["paper"]) + "\n")
    if "keep_best" in rows_by_part:
        sections.append("## The kept best actor (`--keep_best cost_of_transport`, scored on the unseen episodes)\n\n"
                        + runs_table(rows_by_part["keep_best"]) + "\n")
    if "held" in rows_by_part:
        sections.append("## Held near the prior (`--prior_weight`), the kept best actor\n\n"
                        + runs_table(rows_by_part["held"]) + "\n")
    if "from_scratch" in rows_by_part or "from_scratch_paper" in rows_by_part:
        sections.append(from_scratch_section(rows_by_part.get("from_scratch", []),
                                             rows_by_part.get("from_scratch_paper", []), tuned))
    if "w_en" in rows_by_part:
        front = [r for r in rows_by_part["w_en"] if r["task"] == "trot_energy" and r["w_en"] is not None]
        algos = {(r["algo"], r["preset"]) for r in front}
        front += [r for r in rows_by_part.get("variants", []) if r["task"] == "trot_energy"
                  and (r["algo"], r["preset"]) in algos and r["w_en"] is not None
                  and (r["w_en"], r["seed"]) not in {(f["w_en"], f["seed"]) for f in front}]
        groups_w = w_en_groups(front)
        plot_w_en_front(groups_w, os.path.join(args.output, "w_en_front.png"), tuned)
        sections.append("## The w_en front (trot_energy)\n\n" + w_en_table(groups_w) +
                        "\n\n![w_en front](w_en_front.png)\n")
    sections.append("## Every run\n\n" + runs_table(all_rows) + "\n")
    sections.append("## What training changed: each run's first evaluation against its last 20 %\n\n"
                    "The same 5 fixed episodes every time. With `--preset sample_efficient` the first evaluation "
                    "comes while the actor is still in its critic-only warm-up, so it is the tuned gait itself. "
                    "The last column is the lowest-CoT evaluation after the actor's first update among those "
                    "that reached every goal (what `train --keep_best cost_of_transport` keeps in "
                    "best_policy.pt).\n\n"
                    + start_end_table(all_rows) + "\n")
    with open(os.path.join(args.output, "tables.md"), "w") as f:
        f.write("\n".join(sections))
    print(f"wrote {args.results_csv} ({len(all_rows)} runs) and {args.output}/tables.md")
    return 0


def parse(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", help="sweep directory of the four reward variants over seeds (part a)")
    parser.add_argument("--paper", help="sweep directory of the paper's SAC on trot and trot_energy (part b)")
    parser.add_argument("--w_en", help="sweep directory of trot_energy over w_en (part c)")
    parser.add_argument("--keep_best", help="sweep directory of benchmarks/keep_best.sh (the kept best actor)")
    parser.add_argument("--held", help="sweep directories (comma-separated) of benchmarks/prior_weight.sh: the "
                        "learner held near the prior; with --ship its trot_energy median at the paper's w_en (given "
                        "--min_seeds seeds) is shipped as agents/trot_energy/")
    parser.add_argument("--from_scratch", help="sweep directories (comma-separated) of "
                        "benchmarks/from_scratch_variants.sh: the four reward variants from a random actor")
    parser.add_argument("--from_scratch_paper", help="sweep directories (comma-separated) of "
                        "PAPER=1 benchmarks/from_scratch_variants.sh: the paper's SAC from scratch")
    parser.add_argument("--ship", action="store_true", help="copy each variant's median seed to agents/<task>/")
    parser.add_argument("--ship_protocol", choices=("published", "trial"), default="published",
                        help="the shipped evaluation: the published protocol (laelaps_dmc.evaluate.PUBLISHED, "
                             "re-run on the shipped actor) or the trial's own evaluation")
    parser.add_argument("--ship_episodes", type=int, default=None, help="seeds of the published protocol's run "
                        "(default: PUBLISHED's)")
    parser.add_argument("--ship_replicates", type=int, default=None, help="perturbed starts per seed (default: "
                        "PUBLISHED's)")
    parser.add_argument("--min_seeds", type=int, default=3,
                        help="ship a variant only once it has this many finished seeds (the campaign asks for 3)")
    parser.add_argument("--agents_dir", default=os.path.join(ROOT, "agents"))
    parser.add_argument("--results_csv", default=os.path.join(ROOT, "agents", "results.csv"))
    parser.add_argument("--output", default=os.path.join(ROOT, "docs", "results"))
    parser.add_argument("--episodes", type=int, default=10, help="episodes of the Figs. 5-7 evaluation")
    parser.add_argument("--seed", type=int, default=100, help="first seed of the Figs. 5-7 evaluation")
    parser.add_argument("--num_workers", type=int, default=1)
    args = parser.parse_args(argv)
    for name in ("ship_episodes", "ship_replicates"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            parser.error(f"--{name}={getattr(args, name)} must be >= 1")
    if args.episodes < 1:
        parser.error(f"--episodes={args.episodes} must be >= 1")
    if args.min_seeds < 1:
        parser.error(f"--min_seeds={args.min_seeds} must be >= 1")
    return args


if __name__ == "__main__":
    sys.exit(report(parse()))
