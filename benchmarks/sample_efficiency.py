"""Which learner reaches the tuned gait first? The same wall-clock for every configuration, over seeds.

    MUJOCO_GL=egl python benchmarks/sample_efficiency.py --logdir $HOME/bench/se --minutes 30 --seeds 0,1 \
        --configs paper_sac,sac_prior,crossq_prior,droq_prior --parallel 2
    MUJOCO_GL=egl python benchmarks/sample_efficiency.py --logdir $HOME/bench/se --minutes 30 --seeds 0,1 \
        --configs paper_sac_2w,sb3_sac --parallel 1          # the stacks compared, each alone on the machine
    MUJOCO_GL=egl python benchmarks/sample_efficiency.py --logdir $HOME/bench/se --report_only   # tables + plot
    MUJOCO_GL=egl python benchmarks/sample_efficiency.py --from_scratch --logdir $HOME/bench/scratch --minutes 30 \
        --seeds 0,1 --parallel 2                # random actors, no prior: each learner at 5 kHz and at 0.4 ms

Each (configuration, seed) is one `python -m laelaps_dmc.train` run on trot_energy with `--max_train_seconds`
(the same training wall-clock for all, evaluations excluded) and an evaluation on 5 fixed seeded episodes every
`--eval_minutes`. Runs go `--parallel` at a time with one torch thread each (one core per run; `sb3_sac` and
`paper_sac_2w` have 2 environment processes each and run alone, `--parallel 1`); a killed benchmark
continues every unfinished run from its checkpoint when started again with the same arguments (`--resume` is
implied), and finished runs are not run again. `sb3_sac` runs the paper's own stack (Stable Baselines 3 SAC through
the gymnasium ids, 2 environment processes, gradient_steps=2) for the same wall-clock: benchmarks/sb3_sac.py.

Outputs in --logdir: `evaluations.csv` (config, seed, step, train_seconds, cost_of_transport, success, return),
`sample_efficiency.png` (eval CoT, success and return against training minutes and against env steps, mean over
seeds), and the table of the time and steps each run needed to reach the target: every evaluation episode reaches
the goal at a CoT at or below the tuned gait's (agents/tuned_gait/gait.json).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time
from typing import Dict, List, Optional

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
TUNED_GAIT = os.path.join(ROOT, "agents", "tuned_gait", "gait.json")
TASK = "trot_energy"
#: The untrained policy acts the tuned gait and explores near it (std 0.1 of the normalised action); the critics
#: learn alone for the first 2000 updates; a lower initial entropy coefficient.
AT_PRIOR = ["--actor_init_scale", "0.01", "--actor_init_std", "0.1", "--actor_warmup_updates", "2000",
            "--alpha_init", "0.1"]
#: Configurations: name -> train flags (on top of the common ones below).
CONFIGS: Dict[str, List[str]] = {
    "paper_sac": [],
    "sac_nominal": ["--action_prior", "nominal"],
    "sac_tuned": ["--action_prior", TUNED_GAIT],
    "sac_async": ["--async_collection", "--action_prior", "nominal"],
    "crossq_nominal": ["--algo", "crossq", "--action_prior", "nominal"],
    "crossq_tuned": ["--algo", "crossq", "--action_prior", TUNED_GAIT],
    "droq_nominal": ["--algo", "droq", "--action_prior", "nominal"],
    "droq_tuned": ["--algo", "droq", "--action_prior", TUNED_GAIT],
    "sac_prior": ["--action_prior", "tuned", *AT_PRIOR],
    "crossq_prior": ["--algo", "crossq", "--action_prior", "tuned", *AT_PRIOR],
    "droq_prior": ["--algo", "droq", "--action_prior", "tuned", *AT_PRIOR],
    # sac_prior held near the gait by TD3+BC's behaviour term at their strength (alpha 2.5 = prior_weight 0.4).
    "sac_prior_held": ["--action_prior", "tuned", *AT_PRIOR, "--prior_weight", "0.4"],
    # The first try (benchmarks/results: the untrained policy at the prior, but exploring with std 1 and the actor
    # learning from the first update): its deterministic policy fell within 3 minutes.
    "sac_prior_v1": ["--action_prior", "tuned", "--actor_init_scale", "0.01", "--alpha_init", "0.1"],
    # The paper's SAC with 2 environment processes: the like-for-like partner of sb3_sac (2 SubprocVecEnv workers).
    # Both use the whole machine, so they run alone: --configs paper_sac_2w,sb3_sac --parallel 1.
    "paper_sac_2w": ["--num_workers", "2"],
    "sb3_sac": None,  # benchmarks/sb3_sac.py
    # From scratch (--from_scratch): a random actor over the eq. (10) box, no action prior, no prior term. Each learner
    # at its own defaults (paper_sac above; CrossQ and DroQ: learners.py DEFAULTS), SAC at a higher update-to-data
    # ratio, and the tuned setting every learner shares: training physics at 0.4 ms (1.79x cheaper agent steps;
    # evaluations at 5 kHz).
    "sac_utd2": ["--utd_ratio", "2"],
    "crossq_scratch": ["--algo", "crossq"],
    "droq_scratch": ["--algo", "droq"],
    "sac_coarse": ["--train_physics_timestep", "0.0004"],
    "sac_utd2_coarse": ["--utd_ratio", "2", "--train_physics_timestep", "0.0004"],
    "crossq_coarse": ["--algo", "crossq", "--train_physics_timestep", "0.0004"],
    "droq_coarse": ["--algo", "droq", "--train_physics_timestep", "0.0004"],
    # The tuned entropy target: acting the tuned gait (two corners of the box) with a pre-tanh std of 0.4 has an
    # entropy of -36 nats, far below SAC's default target -12 (benchmarks/entropy_at_the_gait.py), so the default
    # entropy coefficient pushes the policy away from the efficient corner. -36 = -3 per action dimension.
    "sac_lowent": ["--target_entropy", "-36"],
    "crossq_lowent": ["--algo", "crossq", "--target_entropy", "-36"],
    # One (x0, y0, a) for all four legs (task argument leg_groups "same": 3 numbers, the space the tuned gait was
    # searched in): the trot's symmetry as structure, no gait given; the lowest-CoT actor that reached every goal kept.
    "sac_same": ["--task_kwargs", '{"leg_groups": "same"}', "--keep_best", "cost_of_transport"],
    "crossq_same": ["--algo", "crossq", "--task_kwargs", '{"leg_groups": "same"}', "--keep_best",
                    "cost_of_transport"],
    # sac_same with the corner's entropy as its target: -3 nats per action dimension, as sac_lowent (sac_same
    # settles at its default -3 with alpha 0.28 and its gait short of the corner the tuned gait sits at).
    "sac_same_lowent": ["--task_kwargs", '{"leg_groups": "same"}', "--keep_best", "cost_of_transport",
                        "--target_entropy", "-9"],
    # sac_same_lowent trained on the energy_cot reward (task trot_cot: eq. (8) plus -w_cot E / (m g) per step, so an
    # episode's return is linear in its CoT), evaluated on the same episodes: at the paper's w_en the eq. (9) energy
    # term is 0.3 % of the return, too small to rank a CoT of 1 above one of 2 (docs/results.md, the w_en front).
    "sac_same_cot": ["--task", "trot_cot", "--task_kwargs", '{"leg_groups": "same"}', "--keep_best",
                     "cost_of_transport", "--target_entropy", "-9"],
    # The same recipe with the PV gains in the action (trot_cot_gains: the shared gait and Kp, Kv of the hips and
    # knees, 7 numbers, -3 nats each; issue 27's learner without a start at the gait-plus-gains), keeping only an
    # actor that holds its heading (issue 27: |yaw| <= 0.1 rad) and with continuous set-points at the step changes
    # (action_blend 0.1 s: the blended gains learners clipped 4x less than the unblended one, docs/results.md).
    "sac_same_cot_gains": ["--task", "trot_cot_gains", "--task_kwargs", '{"leg_groups": "same", "action_blend": 0.1}',
                           "--keep_best", "cost_of_transport", "--keep_best_max_yaw", "0.1", "--target_entropy", "-21"],
    # The from_scratch preset's learner (sac_same_cot) trained at 0.5 ms physics (4 substeps per PV tick: 2.0-2.1x
    # cheaper agent steps, BUILD_NOTES "A coarser physics step for training?"), every evaluation and the kept actor
    # at 5 kHz: does the coarse step transfer for a learner that converges, where the paper's SAC (sac_coarse) did not?
    "sac_same_cot_coarse": ["--task", "trot_cot", "--task_kwargs", '{"leg_groups": "same"}', "--keep_best",
                            "cost_of_transport", "--target_entropy", "-9", "--train_physics_timestep", "0.0005"],
}
#: The from-scratch race (--from_scratch): its configurations, and its own target (every goal at CoT <= 1.2).
FROM_SCRATCH = ("paper_sac", "sac_coarse", "sac_lowent", "crossq_scratch", "crossq_coarse", "crossq_lowent",
                "sac_utd2", "sac_utd2_coarse", "droq_scratch", "droq_coarse", "sac_same", "crossq_same",
                "sac_same_lowent", "sac_same_cot", "sac_same_cot_gains", "sac_same_cot_coarse")
FROM_SCRATCH_COT = 1.2
EVAL_EPISODES = 5


def run_dir(logdir: str, config: str, seed: int) -> str:
    return os.path.join(logdir, f"{config}_seed{seed}")


def command(config: str, seed: int, args) -> List[str]:
    """The training command of one run (resumes when its checkpoint exists)."""
    out = run_dir(args.logdir, config, seed)
    if CONFIGS[config] is None:
        return [sys.executable, os.path.join(HERE, "sb3_sac.py"), "--logdir", out, "--seed", str(seed),
                "--minutes", str(args.minutes), "--eval_minutes", str(args.eval_minutes),
                "--eval_episodes", str(EVAL_EPISODES)]
    cmd = [sys.executable, "-m", "laelaps_dmc.train", "--task", TASK, "--seed", str(seed), "--logdir", out,
           "--total_steps", "10000000", "--max_train_seconds", str(60 * args.minutes), "--eval_every", "0",
           "--eval_every_seconds", str(60 * args.eval_minutes), "--eval_episodes", str(EVAL_EPISODES),
           "--checkpoint_every", "1000", "--torch_threads", "1", "--noprogress", "--preset", "paper",
           *CONFIGS[config]]  # each configuration is its flags over the paper's SAC
    if os.path.exists(os.path.join(out, "checkpoint.pt")):
        cmd.append("--resume")
    return cmd


def finished(config: str, seed: int, args) -> bool:
    """The run has trained its whole budget (its last evaluation row is at or past it)."""
    rows = read_evaluations(run_dir(args.logdir, config, seed))
    return bool(rows) and rows[-1]["train_seconds"] >= 60 * args.minutes - 1e-6


def read_evaluations(path: str) -> List[dict]:
    """The eval rows of a run's metrics.csv as floats (None for blank cells)."""
    csv_path = os.path.join(path, "metrics.csv")
    if not os.path.isfile(csv_path):
        return []
    out = []
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            if row["kind"] != "eval":
                continue
            out.append({k: (float(row[k]) if row.get(k) not in (None, "") else None)
                        for k in ("step", "updates", "train_seconds", "cost_of_transport", "success", "return")})
    return out


def run_all(args):
    """Runs the unfinished (config, seed) pairs, `--parallel` at a time."""
    # Seed-major: a cut-short benchmark has every configuration's first seed before any second one.
    todo = [(c, s) for s in args.seeds for c in args.configs if not finished(c, s, args)]
    running: List[subprocess.Popen] = []
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), OMP_NUM_THREADS="1")
    while todo or running:
        while todo and len(running) < args.parallel:
            config, seed = todo.pop(0)
            os.makedirs(args.logdir, exist_ok=True)
            log = open(os.path.join(args.logdir, f"{config}_seed{seed}.log"), "a")
            print(f"start {config} seed {seed}: {' '.join(command(config, seed, args))}", flush=True)
            running.append(subprocess.Popen(command(config, seed, args), stdout=log, stderr=subprocess.STDOUT,
                                            env=env, cwd=ROOT))
        while all(p.poll() is None for p in running):  # the first run to end frees its core
            time.sleep(2.0)
        for done in [p for p in running if p.poll() is not None]:
            running.remove(done)
            if done.returncode != 0:
                print(f"a run exited with status {done.returncode}: see the .log files in {args.logdir}", flush=True)


def warmup_updates(config: str) -> int:
    """The run's --actor_warmup_updates (0 when not set)."""
    flags_ = CONFIGS.get(config) or []
    return int(flags_[flags_.index("--actor_warmup_updates") + 1]) if "--actor_warmup_updates" in flags_ else 0


def target_cot(args) -> float:
    if args.target_cot is not None:
        return args.target_cot
    with open(TUNED_GAIT) as f:
        return float(json.load(f)["cost_of_transport"])


def first_reaching(rows: List[dict], cot: float) -> Optional[dict]:
    """The first evaluation whose episodes all reach the goal at a mean CoT <= `cot`."""
    for row in rows:
        if row["success"] == 1.0 and row["cost_of_transport"] is not None and row["cost_of_transport"] <= cot:
            return row
    return None


#: A second, looser target: every episode reaches the goal at the CoT the paper reports for trot_energy (section 4).
PAPER_COT = 1.89
#: Evaluations at the end of a run that its summary averages (single evaluations swing: 5 episodes of one policy).
LAST_EVALS = 3


def report(args):
    cot = target_cot(args)
    runs, all_rows = [], []
    for config in args.configs:
        for seed in args.seeds:
            rows = read_evaluations(run_dir(args.logdir, config, seed))
            all_rows += [{"config": config, "seed": seed, **r} for r in rows]
            runs.append((config, seed, rows))
    write_csv(os.path.join(args.logdir, "evaluations.csv"), all_rows)
    plot(os.path.join(args.logdir, "sample_efficiency.png"), all_rows, args.configs, cot)
    targets = [(f"the tuned gait's CoT {cot:.3f}", cot), (f"the paper's CoT {PAPER_COT}", PAPER_COT)]
    if args.from_scratch:
        targets.insert(1, (f"the from-scratch target {FROM_SCRATCH_COT}", FROM_SCRATCH_COT))
    for name, value in targets:
        print(f"\ntarget: every evaluation episode reaches the goal at CoT <= {value:.3f} ({name})")
        print("| config | seed | trained (min) | env steps | minutes to target | env steps to target | "
              "last evaluation: CoT, reached the goal |")
        print("|---|---|---|---|---|---|---|")
        for config, seed, rows in runs:
            hit = first_reaching(rows, value)
            reach = ("not reached", "-") if hit is None else (f"{hit['train_seconds'] / 60:.1f}", f"{hit['step']:.0f}")
            if hit is not None and hit.get("updates") is not None and hit["updates"] <= warmup_updates(config):
                reach = (reach[0] + " (the prior: actor still in warm-up)", reach[1])
            last = rows[-1] if rows else None
            trained = f"{last['train_seconds'] / 60:.1f} | {last['step']:.0f}" if last else "0.0 | 0"
            final = "-" if last is None or last["cost_of_transport"] is None else \
                f"{last['cost_of_transport']:.2f}, {100 * last['success']:.0f} %"
            print(f"| {config} | {seed} | {trained} | {reach[0]} | {reach[1]} | {final} |")
    print(f"\nthe last {LAST_EVALS} evaluations of each run (its final {LAST_EVALS * args.eval_minutes:g} training minutes): "
          "mean CoT and share of the episodes that reached the goal, then the mean over the seeds")
    print("| config | " + " | ".join(f"seed {s}" for s in args.seeds) + " | mean over seeds |")
    print("|---|" + "---|" * (len(args.seeds) + 1))
    for config in args.configs:
        cells, cots, succ = [], [], []
        for c, seed, rows in runs:
            if c != config:
                continue
            tail = [r for r in rows[-LAST_EVALS:] if r["cost_of_transport"] is not None]
            if not tail:
                cells.append("-")
                continue
            cot, ok = float(np.mean([r["cost_of_transport"] for r in tail])), float(np.mean([r["success"] for r in tail]))
            cots.append(cot)
            succ.append(ok)
            cells.append(f"{cot:.2f}, {100 * ok:.0f} %")
        mean = f"{np.mean(cots):.2f}, {100 * np.mean(succ):.0f} %" if cots else "-"
        print(f"| {config} | " + " | ".join(cells) + f" | {mean} |")
    print("\nthe learner's share of the loop (since the run's last resume: collection = physics, policy and the "
          "replay buffer; learner = gradient steps)")
    print("| config | seed | collection (s) | learner (s) | learner share |")
    print("|---|---|---|---|---|")
    for config, seed, _ in runs:
        share = learner_share(run_dir(args.logdir, config, seed))
        if share is not None:
            print(f"| {config} | {seed} | {share['time_collect']:.0f} | {share['time_learn']:.0f} | "
                  f"{100 * share['learner_share']:.0f} % |")
    transfer_gap_table(runs, args.logdir)


def transfer_gap_table(runs, logdir: str):
    """The runs that trained at a coarser physics step: their final actor at that step and at 5 kHz."""
    rows = []
    for config, seed, _ in runs:
        path = os.path.join(run_dir(logdir, config, seed), "transfer_gap.json")
        if os.path.isfile(path):
            with open(path) as f:
                rows.append((config, seed, json.load(f)))
    if not rows:
        return
    print("\nthe transfer gap of the runs trained at a coarser physics step (the final actor on the run's 5 evaluation "
          "episodes at the training step and at the task's 5 kHz)")
    print("| config | seed | step [ms] | CoT at the training step | CoT at 5 kHz | relative gap | goals: training step "
          "-> 5 kHz |")
    print("|---|---|---|---|---|---|---|")
    fmt = lambda v, f="{:.3f}": "-" if v is None else f.format(v)  # noqa: E731
    for config, seed, gap in rows:
        a, b = gap["at_train_physics_timestep"], gap["at_eval_physics_timestep"]
        print(f"| {config} | {seed} | {1e3 * gap['train_physics_timestep']:g} | {fmt(a['cost_of_transport'])} | "
              f"{fmt(b['cost_of_transport'])} | {fmt(gap['cost_of_transport_relative_gap'], '{:+.1%}')} | "
              f"{fmt(a['success'], '{:.0%}')} -> {fmt(b['success'], '{:.0%}')} |")


def learner_share(path: str) -> Optional[dict]:
    """The last `update` row's time split of a run: collection and learner seconds [s] and the learner's share."""
    csv_path = os.path.join(path, "metrics.csv")
    if not os.path.isfile(csv_path):
        return None
    last = None
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            if row["kind"] == "update" and row.get("learner_share") not in (None, ""):
                last = row
    if last is None:
        return None
    return {k: float(last[k]) for k in ("time_collect", "time_learn", "learner_share")}


def write_csv(path: str, rows: List[dict]):
    keys = ("config", "seed", "step", "train_seconds", "cost_of_transport", "success", "return")
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row[k] is None else row[k] for k in keys})


def plot(path: str, rows: List[dict], configs, cot: float):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    for config in configs:
        mine = [r for r in rows if r["config"] == config]
        if not mine:
            continue
        for col, key in enumerate(("cost_of_transport", "success", "return")):
            for row_i, x_key, scale in ((0, "train_seconds", 1 / 60), (1, "step", 1.0)):
                xs, ys = _mean_curve(mine, x_key, key)
                axes[row_i, col].plot(np.asarray(xs) * scale, ys, marker="o", ms=3, label=config)
    for row_i, xlabel in ((0, "training wall-clock [min]"), (1, "env steps")):
        for col, key in enumerate(("eval CoT (5 episodes)", "eval success rate", "eval return")):
            ax = axes[row_i, col]
            ax.set_xlabel(xlabel)
            ax.set_ylabel(key)
            ax.grid(alpha=0.3)
        axes[row_i, 0].axhline(cot, color="k", ls="--", lw=1, label="tuned gait")
        axes[row_i, 0].axhline(PAPER_COT, color="tab:red", ls=":", lw=1, label="paper, trot_energy")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _mean_curve(rows, x_key, y_key):
    """Mean over seeds of y at the k-th evaluation (evaluations fall at the same training minutes)."""
    by_seed: Dict[int, List[dict]] = {}
    for row in rows:
        by_seed.setdefault(row["seed"], []).append(row)
    n = min(len(v) for v in by_seed.values())
    xs, ys = [], []
    for k in range(n):
        x = [v[k][x_key] for v in by_seed.values() if v[k][x_key] is not None]
        y = [v[k][y_key] for v in by_seed.values() if v[k][y_key] is not None]
        if x and y:
            xs.append(float(np.mean(x)))
            ys.append(float(np.mean(y)))
    return xs, ys


def parse(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--logdir", required=True)
    parser.add_argument("--minutes", type=float, default=30.0, help="training wall-clock per run [min]")
    parser.add_argument("--eval_minutes", type=float, default=3.0, help="minutes of training between evaluations")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--configs", default=None, help="default: paper_sac,sac_prior,crossq_prior,droq_prior,sb3_sac "
                        "(with --from_scratch: " + ",".join(FROM_SCRATCH) + ")")
    parser.add_argument("--from_scratch", action="store_true",
                        help="the from-scratch race: random actors, no prior; its configurations and CoT target")
    parser.add_argument("--parallel", type=int, default=2, help="runs at a time (one core each)")
    parser.add_argument("--target_cot", type=float, default=None, help="default: the tuned gait's CoT")
    parser.add_argument("--report_only", action="store_true")
    args = parser.parse_args(argv)
    args.seeds = [int(s) for s in args.seeds.split(",")]
    if args.configs is None:
        args.configs = ",".join(FROM_SCRATCH if args.from_scratch else
                                ("paper_sac", "sac_prior", "crossq_prior", "droq_prior", "sb3_sac"))
    args.configs = [c for c in args.configs.split(",") if c]
    with_prior = [c for c in args.configs if "--action_prior" in (CONFIGS[c] or [])]
    if args.from_scratch and with_prior:
        parser.error(f"--from_scratch runs start from a random actor: {with_prior} have an action prior")
    unknown = [c for c in args.configs if c not in CONFIGS]
    if unknown:
        parser.error(f"unknown --configs {unknown}; valid: {sorted(CONFIGS)}")
    if not (args.minutes > 0 and args.eval_minutes > 0 and args.parallel >= 1 and math.isfinite(args.minutes)):
        parser.error("--minutes, --eval_minutes must be > 0 and --parallel >= 1")
    return args


def main(argv=None):
    args = parse(argv)
    if not args.report_only:
        run_all(args)
    report(args)


if __name__ == "__main__":
    main()
