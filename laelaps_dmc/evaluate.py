"""Evaluate policies on a trotting task: the numbers and plots of the paper's section 4.

    python -m laelaps_dmc.evaluate --policy nominal,agents/trot_energy_sac/policy.pt --episodes 3 \
        --output_dir reports/trot_energy

For each policy (nominal | random | a policy.pt path) it runs deterministic episodes to their end (fall, goal or time
limit) and reports return, length, distance, Cost of Transport, E_act, E_el, success, the largest |yaw| and the final
lateral drift; it writes `report.md`, `report.json` and `evaluation.png` with, per policy, the energy per agent step
(paper Fig. 5), the CoM trajectory from the top and the yaw angle (Fig. 6), the chosen ellipse centres and a radii
(Fig. 7) and the CoT of each policy (Fig. 8b).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Dict, List, Optional, Sequence

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from laelaps_dmc import suite  # noqa: E402
from laelaps_dmc.robot import LEGS, quat_to_rpy  # noqa: E402
from laelaps_dmc.policy import make_policy  # noqa: E402
from laelaps_dmc.rollout import rollout  # noqa: E402


def _free_joint_qposadr(physics) -> int:
    model = physics.model
    free = [j for j in range(model.njnt) if model.jnt_type[j] == 0]  # mjJNT_FREE
    return int(model.jnt_qposadr[free[0]])


def evaluate_episode(env, policy) -> Dict:
    """Runs one episode to its end and returns its summary and per-step traces (plain Python data)."""
    result = rollout(env, policy, seconds=None)
    adr = _free_joint_qposadr(env.physics)
    trunk_xy = result.qpos[:, adr:adr + 2]
    yaw = quat_to_rpy(result.qpos[:, adr + 3:adr + 7])[:, 2]
    last = result.metrics[-1]
    return {
        "return": float(np.sum(result.rewards)),
        "steps": int(len(result.rewards)),
        "distance": float(last["episode_distance"]),
        "cost_of_transport": float(last["cost_of_transport"]),
        "energy_total": float(last["episode_energy_total"]),
        "energy_mechanical": float(last["episode_energy_mechanical"]),
        "energy_electrical": float(last["episode_energy_electrical"]),
        "success": bool(last["success"]),
        "fallen": bool(last["fallen"]),
        "max_abs_yaw": float(np.max(np.abs(yaw))),
        "final_lateral": float(last["lateral_position"]),
        "trace": {
            "time": result.times.tolist(),
            "trunk_xy": trunk_xy.tolist(),
            "yaw": yaw.tolist(),
            "actions": result.actions.tolist(),
            "energy_mechanical": [m["energy_mechanical"] for m in result.metrics],
            "energy_electrical": [m["energy_electrical"] for m in result.metrics],
        },
    }


def evaluate(task: str, policy_spec, episodes: int = 3, seed: int = 0, task_kwargs: Optional[dict] = None) -> Dict:
    """Evaluates one policy over `episodes` seeded episodes (seeds seed, seed + 1, ...)."""
    if episodes < 1:
        raise ValueError(f"episodes={episodes} must be >= 1")
    runs = []
    for i in range(episodes):
        env = suite.load("laelaps", task, task_kwargs={"random": seed + i, **(task_kwargs or {})})
        policy = make_policy(policy_spec, env, seed=seed + i)
        runs.append(evaluate_episode(env, policy))
    keys = ("return", "steps", "distance", "cost_of_transport", "energy_total", "energy_mechanical",
            "energy_electrical", "max_abs_yaw", "final_lateral")
    summary = {k: float(np.nanmean([r[k] for r in runs])) for k in keys}
    summary["success_rate"] = float(np.mean([r["success"] for r in runs]))
    summary["fall_rate"] = float(np.mean([r["fallen"] for r in runs]))
    return {"policy": str(policy_spec), "task": task, "episodes": runs, "summary": summary}


def plot(results: List[Dict], path: str, action_low=None, action_high=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    (ax_en, ax_xy, ax_yaw), (ax_c, ax_a, ax_cot) = axes
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, res in enumerate(results):
        c = colours[i % len(colours)]
        tr = res["episodes"][0]["trace"]
        t = np.asarray(tr["time"])
        label = os.path.basename(res["policy"])
        ax_en.plot(t[1:], tr["energy_mechanical"], color=c, ls="-", label=f"{label}: E_act")
        ax_en.plot(t[1:], tr["energy_electrical"], color=c, ls="--", label=f"{label}: E_el")
        xy = np.asarray(tr["trunk_xy"])
        ax_xy.plot(xy[:, 0], xy[:, 1], color=c, label=label)
        ax_yaw.plot(t, tr["yaw"], color=c, label=label)
        act = np.asarray(tr["actions"]).reshape(-1, 4, 3)
        for leg, marker in zip(range(4), "os^v"):
            ax_c.scatter(act[:, leg, 0], act[:, leg, 1], s=12, color=c, marker=marker,
                         label=f"{label} {LEGS[leg]}" if i == 0 or leg == 0 else None)
            ax_a.plot(t[:-1], act[:, leg, 2], color=c, alpha=0.7)
    if action_low is not None:
        lo, hi = np.asarray(action_low).reshape(4, 3)[0], np.asarray(action_high).reshape(4, 3)[0]
        ax_c.add_patch(plt.Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, color="k"))
    names = [os.path.basename(r["policy"]) for r in results]
    ax_cot.bar(range(len(results)), [r["summary"]["cost_of_transport"] for r in results],
               color=colours[:len(results)])
    ax_cot.set_xticks(range(len(results)), names, rotation=15)
    for ax, title, xl, yl in ((ax_en, "energy per agent step (Fig. 5)", "time [s]", "energy [J]"),
                              (ax_xy, "CoM trajectory, top view (Fig. 6a)", "x [m]", "y [m]"),
                              (ax_yaw, "body yaw (Fig. 6b)", "time [s]", "yaw [rad]"),
                              (ax_c, "ellipse centres (x0, y0) (Fig. 7a)", "x0 [m]", "y0 [m]"),
                              (ax_a, "ellipse radius a (Fig. 7b)", "time [s]", "a [m]"),
                              (ax_cot, "Cost of Transport (Fig. 8b)", "", "CoT")):
        ax.set_title(title)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
    ax_en.legend(fontsize=7)
    ax_xy.legend(fontsize=7)
    ax_c.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def markdown_table(results: List[Dict]) -> str:
    header = ("| policy | episodes | return | steps | distance (m) | CoT | E_act (J) | E_el (J) | success | falls | "
              "max abs yaw (rad) | final y (m) |")
    rows = [header, "|" + "---|" * 12]
    for r in results:
        s = r["summary"]
        rows.append(f"| {r['policy']} | {len(r['episodes'])} | {s['return']:.1f} | {s['steps']:.0f} | "
                    f"{s['distance']:.2f} | {s['cost_of_transport']:.2f} | {s['energy_mechanical']:.0f} | "
                    f"{s['energy_electrical']:.0f} | {s['success_rate']:.0%} | {s['fall_rate']:.0%} | "
                    f"{s['max_abs_yaw']:.3f} | {s['final_lateral']:.3f} |")
    return "\n".join(rows)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m laelaps_dmc.evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="trot_energy", help="task name (%(default)s)")
    parser.add_argument("--policy", default="nominal",
                        help="comma-separated policies: nominal, random or policy.pt paths (%(default)s)")
    parser.add_argument("--episodes", type=int, default=3, help="episodes per policy (%(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="first episode seed (%(default)s)")
    parser.add_argument("--output_dir", default=None, help="write report.md, report.json, evaluation.png here")
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.task not in suite.TASKS_BY_DOMAIN[suite.DOMAIN]:
            raise ValueError(f"unknown task {args.task!r}; valid tasks: {list(suite.TASKS_BY_DOMAIN[suite.DOMAIN])}")
        results = [evaluate(args.task, spec.strip(), args.episodes, args.seed)
                   for spec in args.policy.split(",") if spec.strip()]
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    table = markdown_table(results)
    print(table)
    if args.output_dir:
        os.makedirs(args.output_dir, exist_ok=True)
        env = suite.load("laelaps", args.task)
        spec = env.action_spec()
        plot(results, os.path.join(args.output_dir, "evaluation.png"), spec.minimum, spec.maximum)
        with open(os.path.join(args.output_dir, "report.json"), "w") as f:
            json.dump(results, f)
        command = "python -m laelaps_dmc.evaluate " + " ".join(argv if argv is not None else sys.argv[1:])
        with open(os.path.join(args.output_dir, "report.md"), "w") as f:
            f.write(f"# Evaluation on `{args.task}`\n\nReproduce with `{command}`.\n\n{table}\n\n"
                    "![evaluation](evaluation.png)\n")
        print(f"wrote {args.output_dir}/report.md, report.json, evaluation.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
