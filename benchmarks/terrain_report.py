"""The robust agent's seeds on the robustness benchmark (issue 26): a table, the verdict, and with --ship the median
seed as agents/terrain_trot_energy/, with its ONNX export run on the whole benchmark and frame strips of its hardest
conditions.

    python benchmarks/terrain_report.py --runs $HOME/terrain --ship

* `--runs DIR`: the DIR of `benchmarks/terrain_agent.sh` (one `terrain_seedN` run per seed). A run counts once its
  metrics.csv has reached the config's total_steps; `--ship` needs `--min_seeds` (3) such runs.
* Each finished run's kept actor (`--policy_file`, best_policy.pt: the script trains with `--keep_best return`) is
  copied to `--results_dir`/seedN/ and run on `evaluate --suite robustness` (10 unseen episodes per condition,
  seeds 100-109, 5 kHz) into robustness.json / .md there; a seed whose robustness.json is there is not rerun, so
  the script resumes and the numbers stay in the repository after $HOME is gone.
* The median seed: the runs ordered by the worst condition's goal rate, then the mean goal rate, then the mean CoT
  (lower first), and the middle one taken.
* The verdict is the issue's: the goal reached in >= 95 % of the episodes of every condition, and the flat
  condition's CoT within 15 % of the tuned gait's on the same episodes (its row in `--reference`, the benchmark of
  every other shipped policy).
* `--ship` writes agents/terrain_trot_energy/: policy.pt, config.json, metrics.csv, learning_curve.png, robustness
  .json/.md, policy.onnx (`python -m laelaps_dmc.export`) with robustness_onnx.json/.md (the same benchmark with
  the ONNX file as the policy, in onnxruntime), one PNG strip per hardest condition (`python -m laelaps_dmc.rollout
  --frames`, the first benchmark episode), and a README with the seeds' table and the commands.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import re
import shutil
import subprocess
import sys
from typing import Dict, List, Optional

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from laelaps_dmc import evaluate, plot_training, robustness  # noqa: E402
from laelaps_dmc.learning import checkpoints  # noqa: E402

AGENT_NAME = "terrain_trot_energy"
REFERENCE = os.path.join(ROOT, "benchmarks", "results", "robustness", "robustness.json")
REFERENCE_LABEL = "constant:tuned_gait/gait"
MIN_SUCCESS = 0.95  # the goal rate under every condition
FLAT_COT_MARGIN = 0.15  # the issue's: flat CoT within 15 % of the tuned gait's
STRIPS = 3  # hardest conditions drawn in the README
STRIP_SECONDS = 12.0


def run_progress(run_dir: str) -> Dict:
    """{steps, total_steps}: the last step in the run's metrics.csv and the step count its config asks for."""
    config = checkpoints.read_json(os.path.join(run_dir, "config.json")) or {}
    steps = 0
    path = os.path.join(run_dir, "metrics.csv")
    if os.path.exists(path):
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                if row.get("step"):
                    steps = max(steps, int(float(row["step"])))
    return {"steps": steps, "total_steps": int(config.get("total_steps") or 0)}


def find_runs(runs_dir: str) -> List[Dict]:
    """Every terrain_seedN run under `runs_dir`, by seed, with its progress and whether it is finished."""
    out = []
    for d in glob.glob(os.path.join(runs_dir, "terrain_seed*")):
        m = re.fullmatch(r"terrain_seed(\d+)", os.path.basename(d))
        if m and os.path.isdir(d):
            p = run_progress(d)
            out.append({"seed": int(m.group(1)), "dir": d, **p,
                        "finished": p["total_steps"] > 0 and p["steps"] >= p["total_steps"]})
    return sorted(out, key=lambda r: r["seed"])


def benchmark(policy: str, out_dir: str, label: str, num_workers: int = 1) -> Dict:
    """The robustness benchmark of one policy (its robustness.json in `out_dir` when there, else run and written)."""
    path = os.path.join(out_dir, "robustness.json")
    if os.path.exists(path):
        with open(path) as f:
            return json.load(f)[0]
    p = robustness.DEFAULTS
    results = robustness.run_suite(evaluate.evaluate, [policy], [label], list(robustness.CONDITIONS), p["episodes"],
                                   p["seed"], num_workers=num_workers)
    rel = os.path.relpath(policy, ROOT) if policy.startswith(ROOT + os.sep) else policy
    out_rel = os.path.relpath(out_dir, ROOT) if out_dir.startswith(ROOT + os.sep) else out_dir
    robustness.write_reports(results, out_dir, f"python -m laelaps_dmc.evaluate --suite robustness --policy {rel} "
                                               f"--output_dir {out_rel}")
    return results[0]


def flat_cot(result: Dict) -> Optional[float]:
    return result["conditions"]["flat"]["summary"]["cost_of_transport"]["mean"]


def rank_key(row: Dict):
    s = row["result"]["summary"]
    cot = s["mean_cost_of_transport"]
    return (-s["worst_success"], -s["mean_success"], cot if cot is not None else float("inf"))


def median_row(rows: List[Dict]) -> Dict:
    """The middle of the runs ordered best first by `rank_key` (of an even count, the better of the middle two)."""
    ordered = sorted(rows, key=rank_key)
    return ordered[(len(ordered) - 1) // 2]


def reference_flat_cot(path: str = REFERENCE, label: str = REFERENCE_LABEL) -> Optional[float]:
    """The tuned gait's flat CoT on the benchmark's episodes (None when the reference lacks it)."""
    if not os.path.exists(path):
        return None
    with open(path) as f:
        for r in json.load(f):
            if r["label"] == label:
                return flat_cot(r)
    return None


def verdict(result: Dict, tuned_flat: Optional[float]) -> Dict:
    """The issue's two criteria on one policy's benchmark result."""
    goals = {n: c["summary"]["success"]["mean"] for n, c in result["conditions"].items()}
    below = sorted(n for n, g in goals.items() if g < MIN_SUCCESS)
    flat = flat_cot(result)
    limit = None if tuned_flat is None else (1 + FLAT_COT_MARGIN) * tuned_flat
    flat_ok = bool(flat is not None and limit is not None and flat <= limit)
    return {"conditions_below": below, "every_condition": not below, "flat_cot": flat, "flat_cot_limit": limit,
            "flat_cot_ok": flat_ok, "met": not below and flat_ok}


def table(rows: List[Dict], median: Dict, tuned_flat: Optional[float]) -> str:
    """One row per seed: its steps, goal rate under each condition, the worst, flat and mean CoT."""
    names = robustness._ordered(rows[0]["result"]["conditions"])
    head = "| seed | steps | " + " | ".join(names) + " | worst | flat CoT | mean CoT |"
    lines = [head, "|---|---|" + "---|" * (len(names) + 3)]
    for r in rows:
        res, s = r["result"], r["result"]["summary"]
        cells = [robustness._fmt(res["conditions"][n]["summary"]["success"]["mean"], percent=True) for n in names]
        mark = " (median)" if r is median else ""
        lines.append(f"| {r['seed']}{mark} | {r['steps']} | " + " | ".join(cells) +
                     f" | {s['worst_condition']} {robustness._fmt(s['worst_success'], percent=True)} | "
                     f"{robustness._fmt(flat_cot(res))} | {robustness._fmt(s['mean_cost_of_transport'])} |")
    ref = "n/a" if tuned_flat is None else f"{tuned_flat:.2f}"
    lines += ["", f"The tuned gait's flat CoT on the same episodes: {ref} (`{os.path.relpath(REFERENCE, ROOT)}`)."]
    return "\n".join(lines)


def hardest(result: Dict, k: int = STRIPS) -> List[str]:
    """The k conditions with the lowest goal rate (ties: more falls, then the higher CoT)."""
    def key(name):
        s = result["conditions"][name]["summary"]
        cot = s["cost_of_transport"]["mean"]
        return (s["success"]["mean"], -s["fallen"]["mean"], -(cot if cot is not None else 0.0))
    return sorted(result["conditions"], key=key)[:k]


def _python(*args: str) -> None:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    subprocess.run([sys.executable, *args], cwd=ROOT, check=True, env=env)


def strip_command(name: str, policy: str, png: str) -> List[str]:
    """The rollout of condition `name`'s first benchmark episode, with the policy's own interface (its agent step,
    action layout and ramp, `robustness.policy_task_kwargs`) as the benchmark ran it."""
    c = robustness.CONDITIONS[name]
    kwargs = {**c.task_kwargs, **robustness.policy_task_kwargs(policy)}
    return ["-m", "laelaps_dmc.rollout", "--task", c.task, "--task_kwargs", json.dumps(kwargs), "--policy",
            policy, "--seed", str(robustness.DEFAULTS["seed"]), "--seconds", str(STRIP_SECONDS), "--frames", png,
            "--noprogress"]


def ship(row: Dict, rows: List[Dict], tuned_flat: Optional[float], agents_dir: str, policy_file: str) -> str:
    """agents/terrain_trot_energy/ from the median run (the module docstring); returns the directory."""
    out = os.path.join(agents_dir, AGENT_NAME)
    os.makedirs(out, exist_ok=True)
    shutil.copy2(os.path.join(row["dir"], policy_file), os.path.join(out, "policy.pt"))
    for file in ("config.json", "metrics.csv"):
        shutil.copy2(os.path.join(row["dir"], file), os.path.join(out, file))
    plot_training.plot(out, os.path.join(out, "learning_curve.png"), title=f"{AGENT_NAME}, seed {row['seed']}")
    result = {**row["result"], "label": AGENT_NAME}
    robustness.write_reports([result], out, f"python -m laelaps_dmc.evaluate --suite robustness --policy "
                                            f"agents/{AGENT_NAME}/policy.pt --output_dir agents/{AGENT_NAME}")
    onnx = os.path.join(out, "policy.onnx")
    _python("-m", "laelaps_dmc.export", os.path.join(out, "policy.pt"), "--output", onnx)
    onnx_dir = os.path.join(out, "onnx_benchmark")
    onnx_result = benchmark(onnx, onnx_dir, f"{AGENT_NAME} (ONNX)")
    strips = []
    for name in hardest(result):
        png = os.path.join(out, f"strip_{name}.png")
        _python(*strip_command(name, os.path.join(out, "policy.pt"), png))
        strips.append(name)
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write(readme(row, rows, result, onnx_result, tuned_flat, strips))
    return out


def readme(row: Dict, rows: List[Dict], result: Dict, onnx_result: Dict, tuned_flat: Optional[float],
           strips: List[str]) -> str:
    v = verdict(result, tuned_flat)
    config = checkpoints.read_json(os.path.join(row["dir"], "config.json")) or {}
    s, o = result["summary"], onnx_result["summary"]
    lines = [f"# {AGENT_NAME}: the robust agent, seed {row['seed']} of {len(rows)} ({row['steps']} agent steps)", "",
             "SAC on `terrain_trot_energy` (slopes, bumps and pushes drawn per episode at a curriculum level that "
             "rises with the goals reached, domain randomisation scaled with the level; IMU noise; the critic reads "
             "the privileged state, the actor only the eq. (11) IMU history), started at the tuned gait. The median "
             "seed of `benchmarks/terrain_agent.sh`, chosen by `python benchmarks/terrain_report.py --runs DIR "
             "--ship` (worst condition's goal rate, then the mean goal rate, then the mean CoT).", "",
             "* `policy.pt`: the run's best_policy.pt (the actor of its best-return training evaluation, "
             "`--keep_best return`), deterministic (`laelaps_dmc.load_policy`); `config.json`: every training "
             "setting; `metrics.csv`: its training log, drawn in `learning_curve.png`.",
             f"* `robustness.json` / `robustness.md`: the benchmark (10 unseen episodes per condition, seeds "
             f"100-109, 5 kHz): worst condition {s['worst_condition']} at "
             f"{robustness._fmt(s['worst_success'], percent=True)} of the goals, mean goal rate "
             f"{robustness._fmt(s['mean_success'], percent=True)}, flat CoT {robustness._fmt(v['flat_cot'])}, mean "
             f"CoT {robustness._fmt(s['mean_cost_of_transport'])}. Reproduce with `python -m laelaps_dmc.evaluate "
             f"--suite robustness --policy agents/{AGENT_NAME}/policy.pt --output_dir DIR`.",
             f"* `policy.onnx`: `python -m laelaps_dmc.export agents/{AGENT_NAME}/policy.pt --output "
             f"agents/{AGENT_NAME}/policy.onnx`; `onnx_benchmark/`: the same benchmark with it as the policy, in "
             f"onnxruntime: worst {o['worst_condition']} at {robustness._fmt(o['worst_success'], percent=True)}, "
             f"mean CoT {robustness._fmt(o['mean_cost_of_transport'])}.",
             f"* Retrain: `SEEDS={row['seed']} STEPS={config.get('total_steps', row['total_steps'])} bash "
             "benchmarks/terrain_agent.sh DIR` (DIR outside the work tree; the run resumes from its checkpoint).", "",
             "## The issue's criteria", "",
             f"* >= 95 % of the goals under every condition: {'met' if v['every_condition'] else 'not met'}"
             + ("" if v["every_condition"] else f" (below: {', '.join(v['conditions_below'])})") + ".",
             f"* flat CoT within 15 % of the tuned gait's ({robustness._fmt(tuned_flat)} on the same episodes, so "
             f"<= {robustness._fmt(v['flat_cot_limit'])}): {'met' if v['flat_cot_ok'] else 'not met'} "
             f"({robustness._fmt(v['flat_cot'])}).", "",
             "## The seeds", "", table(rows, row, tuned_flat), "", "## The hardest conditions", ""]
    for name in strips:
        c = result["conditions"][name]["summary"]
        cmd = " ".join(a if " " not in a and "{" not in a else f"'{a}'"
                       for a in strip_command(name, f"agents/{AGENT_NAME}/policy.pt", f"strip_{name}.png"))
        lines += [f"**{name}** ({robustness.CONDITIONS[name].description}): "
                  f"{robustness._fmt(c['success']['mean'], percent=True)} of the goals, "
                  f"{robustness._fmt(c['fallen']['mean'], percent=True)} falls; the first "
                  f"{STRIP_SECONDS:.0f} s of seed {robustness.DEFAULTS['seed']} (`python {cmd}`):", "",
                  f"![{name}](strip_{name}.png)", ""]
    return "\n".join(lines)


def report(args) -> int:
    runs = find_runs(args.runs)
    if not runs:
        print(f"--runs {args.runs}: no terrain_seedN run there (benchmarks/terrain_agent.sh writes them)")
        return 2
    rows = []
    for r in runs:
        if not r["finished"]:
            print(f"seed {r['seed']}: {r['steps']} of {r['total_steps']} steps, not finished; left out")
            continue
        policy = os.path.join(r["dir"], args.policy_file)
        if not os.path.exists(policy):
            print(f"seed {r['seed']}: no {args.policy_file}; left out")
            continue
        out = os.path.join(args.results_dir, f"seed{r['seed']}_{r['steps']}steps")
        os.makedirs(out, exist_ok=True)
        kept = os.path.join(out, args.policy_file)
        if not os.path.exists(kept):
            shutil.copy2(policy, kept)
            shutil.copy2(os.path.join(r["dir"], "config.json"), os.path.join(out, "config.json"))
            shutil.copy2(os.path.join(r["dir"], "metrics.csv"), os.path.join(out, "metrics.csv"))
        rows.append({**r, "result": benchmark(kept, out, f"{AGENT_NAME} seed {r['seed']}", args.num_workers)})
    if not rows:
        print("no finished run to report")
        return 2
    tuned_flat = reference_flat_cot()
    median = median_row(rows)
    text = table(rows, median, tuned_flat)
    v = verdict(median["result"], tuned_flat)
    text += (f"\n\nVerdict on the median seed ({median['seed']}): every condition >= 95 %: "
             f"{'yes' if v['every_condition'] else 'no, ' + ', '.join(v['conditions_below'])}; flat CoT "
             f"{robustness._fmt(v['flat_cot'])} within 15 % of {robustness._fmt(tuned_flat)}: "
             f"{'yes' if v['flat_cot_ok'] else 'no'}.")
    print(text)
    checkpoints.atomic_write_bytes(os.path.join(args.results_dir, "report.md"),
                                   lambda f: f.write(("# The robust agent's seeds\n\n" + text + "\n").encode()))
    if args.ship:
        if len(rows) < args.min_seeds:
            print(f"--ship needs {args.min_seeds} finished seeds, {len(rows)} are; nothing shipped")
            return 1
        print(f"shipped {ship(median, rows, tuned_flat, args.agents_dir, args.policy_file)}")
    return 0


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", required=True, help="the DIR of benchmarks/terrain_agent.sh")
    p.add_argument("--policy_file", default="best_policy.pt",
                   choices=["best_policy.pt", "policy.pt", "selected_policy.pt"],
                   help="which actor of each run is benchmarked and shipped (selected_policy.pt: the one "
                        "benchmarks/select_actor.py chose on validation episodes)")
    p.add_argument("--results_dir", default=os.path.join(ROOT, "benchmarks", "results", "terrain_agent"))
    p.add_argument("--agents_dir", default=os.path.join(ROOT, "agents"))
    p.add_argument("--min_seeds", type=int, default=3, help="finished seeds --ship needs")
    p.add_argument("--num_workers", type=int, default=1, help="processes per benchmark condition")
    p.add_argument("--ship", action="store_true", help="ship the median seed as agents/terrain_trot_energy/")
    args = p.parse_args(argv)
    if args.min_seeds < 1:
        p.error(f"--min_seeds={args.min_seeds} must be >= 1")
    if args.num_workers < 1:
        p.error(f"--num_workers={args.num_workers} must be >= 1")
    return args


if __name__ == "__main__":
    sys.exit(report(parse()))
