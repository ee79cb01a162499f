"""Which of a run's actors to ship: its evaluations' actors (train --keep_eval_actors) scored on the robustness
benchmark's conditions over held-out validation episodes, so the choice is not the noise of the run's 5 top-level
evaluation episodes (issue 26: seed 1's best-return pick was the actor of step 24000 of 60000).

    PATH=$HOME/venv/bin:$PATH MUJOCO_GL=egl python benchmarks/select_actor.py --run $HOME/terrain120k/terrain_seed1 \
        --top 6 --episodes 5 --seed 200 --output_dir $HOME/select/seed1

Candidates: the `--top` evaluations with the highest return, and the last one. Each runs every condition of
`laelaps_dmc.robustness.CONDITIONS` (or `--conditions`) on episodes seed, seed + 1, ... (default 200-204: apart from
the benchmark's 100-109, which stay the test set), and the chosen one ranks first as `terrain_report.py` ranks the
seeds: the highest worst-condition goal rate, then the highest mean goal rate, then the lowest mean CoT. Writes
selection.json (every candidate's summary and per-condition goal rates) and selection.md to --output_dir, and the
chosen actor as selected_policy.pt into the run (`terrain_report.py --policy_file selected_policy.pt` benchmarks
and ships it) and --output_dir; its numbers on the test episodes are then `python -m laelaps_dmc.evaluate --suite robustness --policy .../selected_policy.pt`.
Cost (2026-12-25, one core): 7 candidates at 5 episodes took 10 min (seed 1 of the first recipe, episodes of
1-2 s each); the benchmark's 10 episodes x 12 conditions on the chosen one, 3-4 min (8-10 min when the core was
shared with training).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys

import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

import terrain_report  # noqa: E402  (the seeds' ranking, so a run's actor is chosen as its seed is)
from laelaps_dmc.training.logdir import EVAL_ACTORS_DIR  # noqa: E402

SELECTED_POLICY_FILE = "selected_policy.pt"


def candidates(run_dir: str, top: int):
    """The actor files of the `top` highest-return evaluations and of the last one, by step."""
    folder = os.path.join(run_dir, EVAL_ACTORS_DIR)
    if not os.path.isdir(folder):
        sys.exit(f"--run {run_dir}: no {EVAL_ACTORS_DIR}/ (train it with --keep_eval_actors)")
    rows = []
    for name in sorted(os.listdir(folder)):
        if name.startswith("step_") and name.endswith(".pt"):
            data = torch.load(os.path.join(folder, name), map_location="cpu", weights_only=True)
            ret = data.get("evaluation", {}).get("return")
            ret = float(ret) if ret is not None else -math.inf
            rows.append((int(data["step"]), ret if math.isfinite(ret) else -math.inf,
                         os.path.join(folder, name)))
    if not rows:
        sys.exit(f"--run {run_dir}: {folder} holds no step_<step>.pt")
    chosen = sorted(rows, key=lambda r: -r[1])[:top] + [max(rows)]
    return sorted({r[2]: r for r in chosen}.values())


def main(argv=None) -> int:
    from laelaps_dmc import evaluate, robustness
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True, help="a train --logdir run with eval_actors/")
    p.add_argument("--top", type=int, default=6, help="candidates: the evaluations with the highest return (>= 1)")
    p.add_argument("--episodes", type=int, default=5, help="validation episodes per condition (>= 1)")
    p.add_argument("--seed", type=int, default=200, help="first validation episode seed (keep 100-109 for the test)")
    p.add_argument("--conditions", default="", help="comma-separated robustness conditions (default: all)")
    p.add_argument("--output_dir", required=True)
    args = p.parse_args(argv)
    for name in ("top", "episodes"):
        if getattr(args, name) < 1:
            sys.exit(f"--{name}={getattr(args, name)}: must be an integer >= 1")
    if args.seed <= 109 and args.seed + args.episodes > 100:
        sys.exit(f"--seed {args.seed} with --episodes {args.episodes} overlaps the benchmark's test seeds 100-109")
    try:
        conditions = robustness.check_conditions(args.conditions.split(",") if args.conditions else None)
    except ValueError as e:
        sys.exit(str(e))
    files = candidates(args.run, args.top)
    results = robustness.run_suite(evaluate.evaluate, [f for _, _, f in files], [f"step {s}" for s, _, _ in files],
                                   conditions, args.episodes, args.seed)
    entries = []
    for (step, ret, path), r in zip(files, results):
        flat = terrain_report.flat_cot(r) if "flat" in r["conditions"] else None
        entries.append({"step": step, "eval_return": ret if math.isfinite(ret) else None, "policy": path,
                        "summary": r["summary"],
                        "flat_cost_of_transport": flat,
                        "success": {n: c["summary"]["success"]["mean"] for n, c in r["conditions"].items()}})
    best = min(entries, key=lambda e: terrain_report.rank_key({"result": e}))
    os.makedirs(args.output_dir, exist_ok=True)
    for folder in (args.output_dir, args.run):
        shutil.copyfile(best["policy"], os.path.join(folder, SELECTED_POLICY_FILE + ".tmp"))
        os.replace(os.path.join(folder, SELECTED_POLICY_FILE + ".tmp"), os.path.join(folder, SELECTED_POLICY_FILE))
    command = "python benchmarks/select_actor.py " + " ".join(sys.argv[1:] if argv is None else argv)
    with open(os.path.join(args.output_dir, "selection.json"), "w") as f:
        json.dump({"command": command, "seeds": [args.seed, args.seed + args.episodes - 1], "chosen_step": best["step"],
                   "candidates": entries}, f, indent=1, allow_nan=False)
    lines = [f"# Actor selection on validation episodes {args.seed}-{args.seed + args.episodes - 1}", "",
             f"`{command}`", "", "| step | eval return | worst | mean goal rate | flat CoT | " +
             " | ".join(conditions) + " |", "|---" * (5 + len(conditions)) + "|"]
    for e in entries:
        s, flat, ret = e["summary"], e["flat_cost_of_transport"], e["eval_return"]
        flat_text = f"{flat:.2f}" if flat is not None and math.isfinite(flat) else "n/a"
        ret_text = f"{ret:.1f}" if ret is not None else "n/a"
        lines.append(f"| {e['step']}{' (chosen)' if e is best else ''} | {ret_text} | "
                     f"{s['worst_condition']} {100 * s['worst_success']:.0f} % | {100 * s['mean_success']:.0f} % | "
                     f"{flat_text} | " + " | ".join(f"{100 * e['success'][n]:.0f} %" for n in conditions) + " |")
    with open(os.path.join(args.output_dir, "selection.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
