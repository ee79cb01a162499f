"""The from-scratch runs of one race configuration on 10 unseen episodes (issue 25): a table, the verdict, and with
--ship the median seed as agents/trot_energy_from_scratch/.

    python benchmarks/from_scratch_report.py --runs $HOME/scratch/same --config sac_same_cot --ship

* `--runs DIR`: the --logdir of `benchmarks/sample_efficiency.py --from_scratch` (one `<config>_seedN` run per seed).
  A run counts once its last evaluation is at its training budget (config.json's max_train_seconds).
* Each counted run's kept actor (best_policy.pt: the race's configurations keep the lowest-CoT actor that reached
  every goal on the 5 fixed race episodes) is scored on `--task` (trot_energy, the paper's task; a run trained on
  another reward is scored on the same physics and episodes) with the run's task arguments, 10 episodes from seed
  100, 5 kHz. Its config.json, metrics.csv, best_policy.pt and that evaluation (evaluation/report.json, .md, .png)
  go to `--results_dir`/<config>_seedN/; a seed whose evaluation is there is not rerun, so the script resumes and
  the numbers stay in the repository after $HOME is gone.
* The race's reading beside it: the training minutes of the first race evaluation that reached every goal at
  CoT <= 1.2, and the step and minute of the kept actor.
* The verdict is the issue's, per seed: every goal of the 10 episodes at a mean CoT <= 1.2 (moonshot: <= 0.95),
  from an actor kept within 2 h of training. The median seed is the middle one by that CoT.
* Every scored seed is a row of `--results_csv` (agents/results.csv; campaign `from_scratch_race`, the sweep's
  columns, the kept actor's step and training seconds; rows of other campaigns kept), so the file has every run.
* `--ship` writes agents/trot_energy_from_scratch/: policy.pt, config.json, metrics.csv, learning_curve.png,
  evaluation.json / report.md / evaluation.png and a README with the seeds' table, the evaluation command and the
  retrain command (`python -m laelaps_dmc.train --preset from_scratch --seed N`).
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import re
import shutil
import sys
from typing import Dict, List, Optional

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from laelaps_dmc import evaluate, plot_training, statistics  # noqa: E402
from laelaps_dmc.learning import checkpoints  # noqa: E402

AGENT_NAME = "trot_energy_from_scratch"
TARGET_COT = 1.2  # the issue's: every goal at CoT <= 1.2 ...
MOONSHOT_COT = 0.95  # ... moonshot <= 0.95
BUDGET_MINUTES = 120.0  # ... within 2 h of training on the 2-core machine
EPISODES, FIRST_SEED = 10, 100  # unseen episodes (the race evaluates on seeds 10000 + run seed)
POLICY_FILE = "best_policy.pt"


def evaluations(run_dir: str) -> List[Dict]:
    """The run's periodic evaluation rows (kind eval): step, train minutes, CoT (None when undefined), success."""
    path = os.path.join(run_dir, "metrics.csv")
    out = []
    if not os.path.exists(path):
        return out
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if row.get("kind") != "eval":
                continue
            cot = row.get("cost_of_transport") or ""
            out.append({"step": int(float(row["step"])), "minutes": float(row["train_seconds"] or 0) / 60,
                        "cost_of_transport": float(cot) if cot not in ("", "nan") else None,
                        "success": float(row["success"] or 0)})
    return out


def find_runs(runs_dir: str, config: str) -> List[Dict]:
    """Every `<config>_seedN` run under `runs_dir`, by seed, with its evaluations and whether its budget is spent."""
    out = []
    for d in glob.glob(os.path.join(runs_dir, f"{config}_seed*")):
        m = re.fullmatch(re.escape(config) + r"_seed(\d+)", os.path.basename(d))
        if not (m and os.path.isdir(d)):
            continue
        cfg = checkpoints.read_json(os.path.join(d, "config.json")) or {}
        evals = evaluations(d)
        budget = float(cfg.get("max_train_seconds") or 0) / 60
        out.append({"seed": int(m.group(1)), "dir": d, "config": cfg, "evaluations": evals,
                    "budget_minutes": budget,
                    "finished": bool(evals) and budget > 0 and evals[-1]["minutes"] >= budget - 1e-6})
    return sorted(out, key=lambda r: r["seed"])


def race_reading(evals: List[Dict], target: float = TARGET_COT) -> Dict:
    """The first race evaluation with every goal at CoT <= target, and the kept one (the lowest CoT with every
    goal, as `--keep_best cost_of_transport` keeps it; None when no evaluation reached every goal)."""
    ok = [e for e in evals if e["success"] >= 1.0 and e["cost_of_transport"] is not None]
    first = next((e for e in ok if e["cost_of_transport"] <= target), None)
    kept = min(ok, key=lambda e: e["cost_of_transport"]) if ok else None
    return {"first_at_target": first, "kept": kept}


def unseen(run: Dict, out_dir: str, task: str) -> Dict:
    """The kept actor on the unseen episodes (evaluation/report.json in `out_dir` when there, else run and written
    with the run's files beside it)."""
    path = os.path.join(out_dir, "evaluation", "report.json")
    if os.path.exists(path):
        with open(path) as f:
            return json.load(f)[0]
    os.makedirs(os.path.join(out_dir, "evaluation"), exist_ok=True)
    for name in ("config.json", "metrics.csv", POLICY_FILE):
        shutil.copy2(os.path.join(run["dir"], name), os.path.join(out_dir, name))
    policy = os.path.join(out_dir, POLICY_FILE)
    task_kwargs = dict(run["config"].get("task_kwargs") or {})
    result = evaluate.evaluate(task, policy, EPISODES, FIRST_SEED, task_kwargs=task_kwargs)
    _write_evaluation(result, os.path.join(out_dir, "evaluation"), task, _relative(policy), task_kwargs)
    return result


def _relative(path: str) -> str:
    return os.path.relpath(path, ROOT) if os.path.abspath(path).startswith(ROOT + os.sep) else path


def evaluation_command(task: str, policy: str, task_kwargs: Dict, out_dir: str) -> str:
    flag = f" --task_kwargs '{json.dumps(task_kwargs)}'" if task_kwargs else ""
    return (f"python -m laelaps_dmc.evaluate --task {task} --policy {policy} --episodes {EPISODES} "
            f"--seed {FIRST_SEED}{flag} --output_dir {_relative(out_dir)}")


def _write_evaluation(result: Dict, out_dir: str, task: str, policy: str, task_kwargs: Dict) -> None:
    with open(os.path.join(out_dir, "report.json"), "w") as f:
        f.write(evaluate.report_json([result]))
    evaluate.plot([result], os.path.join(out_dir, "evaluation.png"))
    with open(os.path.join(out_dir, "report.md"), "w") as f:
        f.write(evaluate.report_markdown([result], task, evaluation_command(task, policy, task_kwargs, out_dir)))


def cot_of(result: Dict) -> Optional[float]:
    return result["summary"]["cost_of_transport"]["mean"]


def verdict(row: Dict) -> Dict:
    """The issue's criteria on one seed (its unseen evaluation and its race reading)."""
    s, kept = row["result"]["summary"], row["race"]["kept"]
    cot = cot_of(row["result"])
    in_time = kept is not None and kept["minutes"] <= BUDGET_MINUTES + 1e-6
    every_goal = s["success"]["mean"] >= 1.0
    return {"every_goal": every_goal, "in_time": in_time,
            "met": bool(every_goal and in_time and cot is not None and cot <= TARGET_COT),
            "moonshot": bool(every_goal and in_time and cot is not None and cot <= MOONSHOT_COT)}


def median_row(rows: List[Dict]) -> Dict:
    """The middle seed by unseen CoT (a seed without a CoT last; of an even count, the better of the middle two)."""
    ordered = sorted(rows, key=lambda r: (cot_of(r["result"]) is None, cot_of(r["result"]) or 0.0))
    return ordered[(len(ordered) - 1) // 2]


def _minutes(e: Optional[Dict]) -> str:
    return "never" if e is None else f"{e['minutes']:.0f} min (step {e['step']})"


def table(rows: List[Dict], median: Optional[Dict] = None) -> str:
    lines = ["| seed | trained | first race evaluation, every goal at CoT <= 1.2 | kept actor (race CoT) | "
             "CoT, 10 unseen episodes [95 %] | reached the goal | max abs yaw (rad) | speed (m/s) | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s, ci = r["result"]["summary"], r["result"]["ci95"]
        cot = (statistics.format_interval({"mean": s["cost_of_transport"]["mean"], **ci["cost_of_transport"]}, 2)
               if s["cost_of_transport"]["mean"] is not None else "n/a")
        kept = r["race"]["kept"]
        v = r["verdict"]
        word = "moonshot" if v["moonshot"] else ("met" if v["met"] else "not met")
        last = r["evaluations"][-1]["minutes"] if r["evaluations"] else 0.0
        kept_cot = "" if kept is None else f" ({kept['cost_of_transport']:.2f})"
        lines.append(f"| {r['seed']}{' (median)' if r is median else ''} | {last:.0f} min | "
                     f"{_minutes(r['race']['first_at_target'])} | {_minutes(kept)}{kept_cot} | {cot} | "
                     f"{100 * s['success']['mean']:.0f} % | {s['max_abs_yaw']['mean']:.3f} | "
                     f"{s['speed']['mean']:.3f} | {word} |")
    return "\n".join(lines)


def retrain_command(row: Dict, preset: str = "from_scratch") -> str:
    """`train --preset <preset>` with the run's seed, plus every setting in which the run's config.json differs from
    what the preset gives (so the command repeats the run whatever the preset becomes)."""
    from absl import flags as absl_flags
    from laelaps_dmc import config as config_lib, train
    argv = [f"--preset={preset}", f"--seed={row['seed']}"]
    fv = absl_flags.FlagValues()
    train.define_flags(fv)
    fv(["train", *argv])
    requested = train.config_from_flags(fv)[0]
    saved = config_lib.RunConfig.from_dict(row["config"])
    fields = [f for f in config_lib.RUN_FIELDS + config_lib.LEARNER_FIELDS if f in _RUN_DEFINING]
    for field, value, _ in config_lib.differences(saved, requested, fields):
        if isinstance(value, dict):
            argv.append(f"--{field}='{json.dumps(value)}'")
        else:
            argv.append(f"--{field}={','.join(map(str, value)) if isinstance(value, (list, tuple)) else value}")
    return "python -m laelaps_dmc.train " + " ".join(argv)


#: The settings a retrain command repeats: what is learned (config.IDENTITY_FIELDS) and when it stops and is scored.
_RUN_DEFINING = ("task", "task_kwargs", "environment_kwargs", "train_physics_timestep", "total_steps",
                 "max_train_seconds", "eval_every", "eval_every_seconds", "eval_episodes", "keep_best", "num_workers",
                 "frames_per_batch", "torch_threads", "algo", "utd_ratio", "target_entropy", "lr", "batch_size",
                 "buffer_size", "gamma", "tau", "hidden_sizes", "learning_starts", "alpha_init", "action_prior",
                 "prior_weight", "actor_init_scale", "actor_init_std", "actor_warmup_updates")


def _non_default_flags(args) -> str:
    """The flags beyond --runs and --config that differ from their defaults, as the command line gives them."""
    parser, out = _parser(), ""
    for name in ("task", "min_seeds", "results_dir", "results_csv", "agents_dir"):
        value, default = getattr(args, name), parser.get_default(name)
        if name.endswith(("_dir", "_csv")) and value:  # paths: the same file however it is spelt
            value = _relative(os.path.abspath(value))
            default = _relative(default)
        if value != default:
            out += f" --{name} {value if value != '' else repr('')}"
    return out


def ship(median: Dict, rows: List[Dict], agents_dir: str, task: str, results_dir: str) -> str:
    """Writes agents/<AGENT_NAME>/ from the median seed; returns the directory."""
    out = os.path.join(agents_dir, AGENT_NAME)
    os.makedirs(out, exist_ok=True)
    src = os.path.join(results_dir, f"{median['label']}")
    shutil.copy2(os.path.join(src, POLICY_FILE), os.path.join(out, "policy.pt"))
    for name in ("config.json", "metrics.csv"):
        shutil.copy2(os.path.join(src, name), os.path.join(out, name))
    plot_training.plot(out, os.path.join(out, "learning_curve.png"), title=f"{AGENT_NAME}, seed {median['seed']}")
    result = dict(median["result"], label=AGENT_NAME)
    task_kwargs = dict(median["config"].get("task_kwargs") or {})
    policy = f"agents/{AGENT_NAME}/policy.pt"
    with open(os.path.join(out, "evaluation.json"), "w") as f:
        f.write(evaluate.report_json([result]))
    evaluate.plot([result], os.path.join(out, "evaluation.png"))
    command = evaluation_command(task, policy, task_kwargs, out)
    with open(os.path.join(out, "report.md"), "w") as f:
        f.write(evaluate.report_markdown([result], task, command))
    kept, cfg = median["race"]["kept"], median["config"]
    s, ci = result["summary"], result["ci95"]
    cot = statistics.format_interval({"mean": s["cost_of_transport"]["mean"], **ci["cost_of_transport"]}, 3)
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write(f"# trot_energy from scratch: SAC, {median['config_name']}, seed {median['seed']}\n\n"
                f"The median of {len(rows)} seeds of the from-scratch race configuration `{median['config_name']}` "
                f"(`benchmarks/sample_efficiency.py --from_scratch`; `python -m laelaps_dmc.train --preset "
                f"from_scratch` is the same recipe): a random actor, no action prior, no prior "
                f"term, trained on `{cfg.get('task')}` with task arguments `{json.dumps(task_kwargs)}` for "
                f"{median['evaluations'][-1]['minutes']:.0f} training minutes on one core of the 2-core "
                f"development machine.\n\n"
                f"* `policy.pt`: the actor of the run's lowest-CoT race evaluation that reached every goal "
                f"(`--keep_best cost_of_transport`; step {kept['step']}, {kept['minutes']:.0f} training minutes), "
                f"deterministic (`laelaps_dmc.load_policy`); it acts {len(cfg.get('action_low') or [])} numbers "
                f"(`leg_groups`), expanded to eq. (10)'s 12 by the task. `config.json`: every training setting; "
                f"`metrics.csv`: its training log, drawn in `learning_curve.png`.\n"
                f"* `evaluation.json` / `report.md` / `evaluation.png`: the actor on `{task}`, the paper's task (the "
                f"same physics and episodes as the training task; only the reward differs), "
                f"{evaluate.protocol_text(result)[0].lower()}{evaluate.protocol_text(result)[1:]} CoT {cot}, the goal reached in {100 * s['success']['mean']:.0f} % of them, max |yaw| "
                f"{s['max_abs_yaw']['mean']:.3f} rad. Reproduce with `{command}`.\n"
                f"* Retrain with `{retrain_command(median)}`.\n\n"
                f"## The seeds\n\n{table(rows, median)}\n\n"
                f"The race's evaluations are 5 fixed episodes every 5 training minutes (seeds 10000 + the run's "
                f"seed); the unseen episodes are seeds {FIRST_SEED}-{FIRST_SEED + EPISODES - 1}. Per-seed files: "
                f"`{_relative(results_dir)}`.\n")
    return out


#: agents/results.csv's campaign label of these runs (the others: benchmarks/campaign_report.py).
CAMPAIGN = "from_scratch_race"


def results_row(row: Dict, task: str) -> Dict:
    """The seed as a row of agents/results.csv: the sweep's columns (sweeps.results.RESULT_COLUMNS) for the kept
    actor's unseen evaluation, with the convergence of the run's evaluation return."""
    import campaign_report  # benchmarks/, beside this script
    s, ci, cfg, kept = row["result"]["summary"], row["result"]["ci95"], row["config"], row["race"]["kept"]
    seeds = row["result"].get("seeds") or [FIRST_SEED + i for i in range(EPISODES)]
    return {campaign_report.CAMPAIGN_COLUMN: CAMPAIGN, "trial": row["label"], "task": cfg.get("task"),
            "algo": (cfg.get("learner") or {}).get("algo"), "preset": row["config_name"], "seed": row["seed"],
            "w_en": (cfg.get("task_kwargs") or {}).get("w_en"), "total_steps": cfg.get("total_steps"),
            "steps": kept["step"] if kept else None, "train_seconds": 60.0 * kept["minutes"] if kept else None,
            "policy": POLICY_FILE, "eval_episodes": len(seeds), "eval_seeds": f"{seeds[0]}-{seeds[-1]}",
            "cost_of_transport": s["cost_of_transport"]["mean"],
            "cost_of_transport_low": ci["cost_of_transport"]["low"],
            "cost_of_transport_high": ci["cost_of_transport"]["high"],
            "cost_of_transport_episodes": s["cost_of_transport"].get("episodes"),
            **{k: s[k]["mean"] for k in ("success", "speed", "max_abs_yaw", "distance", "fallen") if k in s},
            "train_physics_timestep": cfg.get("train_physics_timestep") or None,
            "convergence": campaign_report.convergence(row["dir"])}


def report(args) -> int:
    runs = [r for r in find_runs(args.runs, args.config) if r["finished"] or args.unfinished]
    if not runs:
        raise SystemExit(f"no finished {args.config}_seedN run in {args.runs} (--unfinished scores runs still "
                         "training)")
    rows = []
    for r in runs:
        label = f"{args.config}_seed{r['seed']}"
        if not os.path.exists(os.path.join(r["dir"], POLICY_FILE)):
            print(f"{label}: no {POLICY_FILE} yet (no race evaluation reached every goal): skipped")
            continue
        out_dir = os.path.join(args.results_dir, label)
        if args.unfinished and not r["finished"] and os.path.isdir(out_dir):
            shutil.rmtree(out_dir)  # a run still training: score its current kept actor, not a cached one
        result = unseen(r, out_dir, args.task)
        row = {**r, "label": label, "config_name": args.config, "result": result,
               "race": race_reading(r["evaluations"])}
        row["verdict"] = verdict(row)
        rows.append(row)
    if not rows:
        raise SystemExit("no run has a kept actor yet")
    if args.results_csv and not args.unfinished:
        import campaign_report
        campaign_report.write_results_csv(args.results_csv, [results_row(r, args.task) for r in rows], [CAMPAIGN])
    median = median_row(rows)
    met = sum(r["verdict"]["met"] for r in rows)
    text = [f"# From scratch: {args.config}, {len(rows)} seeds on 10 unseen episodes\n",
            f"Written by `python benchmarks/from_scratch_report.py --runs {args.runs} --config {args.config}"
            f"{_non_default_flags(args)}`; "
            f"the kept actors on `{args.task}`, seeds {FIRST_SEED}-{FIRST_SEED + EPISODES - 1}, 5 kHz.\n",
            table(rows, median) + "\n",
            f"The issue's target (every goal at CoT <= {TARGET_COT} within {BUDGET_MINUTES:.0f} training minutes, "
            f"on each of 3 seeds): met on {met} of {len(rows)} seeds; moonshot (<= {MOONSHOT_COT}) on "
            f"{sum(r['verdict']['moonshot'] for r in rows)}.\n"]
    if args.ship:
        if len(rows) < args.min_seeds or any(not r["finished"] for r in runs):
            text.append(f"Not shipped: {len(rows)} finished seeds, {args.min_seeds} needed.\n")
        else:
            out = ship(median, rows, args.agents_dir, args.task, args.results_dir)
            text.append(f"Shipped: `{_relative(out)}` (seed {median['seed']}).\n")
    os.makedirs(args.results_dir, exist_ok=True)
    with open(os.path.join(args.results_dir, f"{args.config}_report.md"), "w") as f:
        f.write("\n".join(text))
    print("\n".join(text))
    return 0


def parse(argv=None):
    return _check(_parser(), argv)


def _parser():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", required=True, help="the --logdir of sample_efficiency.py --from_scratch")
    parser.add_argument("--config", required=True, help="the race configuration, e.g. sac_same_cot")
    parser.add_argument("--task", default="trot_energy", help="the task the kept actors are scored on")
    parser.add_argument("--ship", action="store_true", help=f"write the median seed to agents/{AGENT_NAME}/")
    parser.add_argument("--min_seeds", type=int, default=3, help="ship only with this many finished seeds")
    parser.add_argument("--unfinished", action="store_true", help="also score runs still training (their "
                        "current best_policy.pt; never shipped, not cached)")
    parser.add_argument("--agents_dir", default=os.path.join(ROOT, "agents"))
    parser.add_argument("--results_csv", default=os.path.join(ROOT, "agents", "results.csv"),
                        help="every scored seed as a row (campaign from_scratch_race); '' to leave it alone")
    parser.add_argument("--results_dir", default=os.path.join(ROOT, "benchmarks", "results", "from_scratch", "same"),
                        help="where each seed's files and the report go")
    return parser


def _check(parser, argv=None):
    args = parser.parse_args(argv)
    if not os.path.isdir(args.runs):
        parser.error(f"--runs: {args.runs!r} is not a directory")
    if not re.fullmatch(r"[A-Za-z0-9_]+", args.config):
        parser.error(f"--config={args.config!r}: a configuration name (letters, digits, _)")
    if args.min_seeds < 1:
        parser.error(f"--min_seeds={args.min_seeds} must be >= 1")
    from laelaps_dmc import suite
    if args.task not in suite.TASKS_BY_DOMAIN["laelaps"]:
        parser.error(f"--task={args.task!r}; valid tasks: {sorted(suite.TASKS_BY_DOMAIN['laelaps'])}")
    return args


if __name__ == "__main__":
    sys.exit(report(parse()))
