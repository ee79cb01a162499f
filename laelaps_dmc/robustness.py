"""The robustness benchmark: every policy under the conditions a real robot meets off the lab's flat floor.

    python -m laelaps_dmc.evaluate --suite robustness \
        --policy nominal,constant:agents/tuned_gait/gait.json,agents/trot_energy/policy.pt \
        --output_dir reports/robustness

Each condition (`CONDITIONS`) is a task and its task arguments; each policy runs the same `--episodes` (10) seeded
deterministic episodes (seeds `--seed` = 100, 101, ...; no training run uses them: train's collectors draw from the
run's own seed stream and its evaluations from seed + 10000, `tune_gait` searches on 0-4) under every condition.
Per condition: the goal rate, the fall rate, the CoT with its 95 % interval and the mean |yaw|; per policy one summary
line: the worst condition's goal rate and the mean CoT over the conditions.

The conditions and where their sizes come from:
  * flat: the paper's trot_energy;
  * slopes of -8, -4, +4 and +8 deg (`slope_trot_energy`): either side of the 6 deg downhill on which the tuned
    gait and the flat-trained agents were seen to turn away from the goal, and as steep uphill;
  * rough ground of 2, 4 and 6 cm amplitude (`rough_trot_energy`, its default 0.15 m bump width): either side of
    the task's default 3 cm, at which the tuned gait already misses most goals;
  * domain randomisation on flat ground and on 4 cm rough ground, at the fractions of docs/tasks.md: every body's
    mass +-10 %, ground friction +-30 %, K_T and R +-10 %, the PV gains +-20 % (the parameters ASSUMED in the model
    are the ones the fractions cover: BUILD_NOTES.md, model parameters);
  * a treadmill whose belt speed changes every 5 s to a new speed drawn from 0.25 +- 0.10 m/s
    (`treadmill_trot_energy`): the paper's lab set-up with an operator turning the dial;
  * lateral pushes of 10 N s (0.25 m/s of lateral velocity on the 40 kg robot) every 2-4 s (`laelaps_dmc.env.pushes`).

`nominal` is each condition task's own constant action (on a slope: the level nominal shifted with the incline, so it
knows the slope); a `constant:` gait or a `policy.pt` acts the same whatever the condition.
"""

from __future__ import annotations

import collections
import json
import math
import os
from typing import Dict, List, Optional, Sequence

from laelaps_dmc import statistics

#: One condition: the task and its arguments.
Condition = collections.namedtuple("Condition", ("task", "task_kwargs", "description"))
#: Domain randomisation at the fractions of docs/tasks.md.
DOMAIN_RANDOMIZATION = {"randomize_mass": 0.1, "randomize_friction": 0.3, "randomize_torque_constant": 0.1,
                        "randomize_resistance": 0.1, "randomize_gains": 0.2}
#: The lateral push of the benchmark [N s].
PUSH = 10.0
CONDITIONS: Dict[str, Condition] = {
    "flat": Condition("trot_energy", {}, "level ground (the paper's)"),
    "slope_-8deg": Condition("slope_trot_energy", {"slope": -8.0}, "8 deg downhill"),
    "slope_-4deg": Condition("slope_trot_energy", {"slope": -4.0}, "4 deg downhill"),
    "slope_+4deg": Condition("slope_trot_energy", {"slope": 4.0}, "4 deg uphill"),
    "slope_+8deg": Condition("slope_trot_energy", {"slope": 8.0}, "8 deg uphill"),
    "rough_2cm": Condition("rough_trot_energy", {"amplitude": 0.02}, "rough ground, 2 cm"),
    "rough_4cm": Condition("rough_trot_energy", {"amplitude": 0.04}, "rough ground, 4 cm"),
    "rough_6cm": Condition("rough_trot_energy", {"amplitude": 0.06}, "rough ground, 6 cm"),
    "dr_flat": Condition("trot_energy", dict(DOMAIN_RANDOMIZATION), "domain randomisation, level ground"),
    "dr_rough_4cm": Condition("rough_trot_energy", {"amplitude": 0.04, **DOMAIN_RANDOMIZATION},
                              "domain randomisation, rough ground 4 cm"),
    "treadmill_changing": Condition("treadmill_trot_energy", {"belt_speed": 0.25, "belt_speed_change": 0.10,
                                                              "belt_speed_interval": 5.0},
                                    "treadmill, belt 0.25 +- 0.10 m/s, new speed every 5 s"),
    "push_10Ns": Condition("trot_energy", {"push": PUSH}, "lateral pushes of 10 N s every 2-4 s"),
}
#: The benchmark's own protocol (the evaluate flags it uses when they are not given).
DEFAULTS = {"episodes": 10, "seed": 100, "replicates": 1, "perturbation": 0.0}


def check_conditions(names: Optional[Sequence[str]]) -> List[str]:
    """The condition names to run (all when `names` is empty); ValueError naming an unknown one."""
    names = list(names or CONDITIONS)
    unknown = [n for n in names if n not in CONDITIONS]
    if unknown:
        raise ValueError(f"unknown conditions {unknown}; valid: {list(CONDITIONS)}")
    return names


def check_task_kwargs(task_kwargs: Optional[Dict], conditions: Sequence[str]) -> Dict:
    """The task arguments given for every condition (e.g. a gains policy's `action_blend`); ValueError naming any
    that would change a condition itself (its slope, bumps, randomisation, push or belt)."""
    task_kwargs = dict(task_kwargs or {})
    clash = sorted({k for n in conditions for k in CONDITIONS[n].task_kwargs} & set(task_kwargs))
    if clash:
        raise ValueError(f"task arguments {clash} are set by the conditions themselves; drop them (the conditions' "
                         f"own arguments: {', '.join(f'{n} {dict(CONDITIONS[n].task_kwargs)}' for n in conditions)})")
    return task_kwargs


def policy_task_kwargs(spec) -> Dict:
    """The task arguments a policy brings to every condition: how it meets a task (its agent step, its action's
    layout, its observation; `policy.INTERFACE_KWARGS`) as trained, from a policy.pt or an exported .onnx. {} for
    the constant and named policies."""
    from laelaps_dmc.learning import policy as policy_lib
    return policy_lib.interface_kwargs(spec)


def run_suite(evaluate_fn, specs: Sequence[str], labels: Sequence[str], conditions: Sequence[str], episodes: int,
              seed: int, replicates: int = 1, perturbation: float = 0.0, num_workers: int = 1, progress: bool = False,
              resamples: int = statistics.DEFAULT_RESAMPLES, bootstrap_seed: int = 0,
              task_kwargs: Optional[Dict] = None) -> List[Dict]:
    """Every policy under every condition: one entry per policy with its per-condition results and its summary.

    Each condition runs with its own task arguments, a policy.pt's `policy_task_kwargs` (a policy trained with a
    0.1 s agent step acts every 0.1 s under every condition) and `task_kwargs` (`check_task_kwargs`).

    evaluate_fn: `laelaps_dmc.evaluate.evaluate` (passed in: that command calls this module)."""
    task_kwargs = check_task_kwargs(task_kwargs, conditions)
    out = []
    for spec, label in zip(specs, labels):
        per_condition = {}
        own = policy_task_kwargs(spec)
        for name in conditions:
            c = CONDITIONS[name]
            kwargs = {**c.task_kwargs, **own, **task_kwargs}
            r = evaluate_fn(c.task, spec, episodes, seed, kwargs, num_workers, resamples, bootstrap_seed,
                            label=f"{label} / {name}", replicates=replicates, perturbation=perturbation,
                            progress=progress)
            per_condition[name] = condition_result(r, c, kwargs)
        out.append({"label": label, "policy": str(spec), "conditions": per_condition,
                    "summary": policy_summary(per_condition)})
    return out


def condition_result(result: Dict, condition: Condition, task_kwargs: Optional[Dict] = None) -> Dict:
    """One evaluate entry without its per-step traces: the task, the arguments it ran with (the condition's unless
    `task_kwargs` is given), the episodes' records, the means."""
    episodes = [{k: v for k, v in e.items() if k != "trace"} for e in result["episodes"]]
    kwargs = dict(condition.task_kwargs if task_kwargs is None else task_kwargs)
    return {"task": condition.task, "task_kwargs": kwargs, "description": condition.description,
            "seeds": result["seeds"], "replicates": result["replicates"], "perturbation": result["perturbation"],
            "episodes": episodes, "summary": result["summary"], "ci95": result["ci95"]}


def policy_summary(per_condition: Dict[str, Dict]) -> Dict:
    """The worst condition (lowest goal rate; ties: the more falls, then the first listed), its goal rate, and the
    mean CoT over the conditions whose CoT is defined (with how many that is)."""
    def goals(name):
        return per_condition[name]["summary"]["success"]["mean"]

    def falls(name):
        return per_condition[name]["summary"]["fallen"]["mean"]

    names = list(per_condition)
    worst = min(names, key=lambda n: (goals(n), -falls(n), names.index(n)))
    cots = [per_condition[n]["summary"]["cost_of_transport"]["mean"] for n in names]
    cots = [c for c in cots if c is not None and math.isfinite(c)]
    return {"worst_condition": worst, "worst_success": goals(worst),
            "mean_success": sum(goals(n) for n in names) / len(names),
            "mean_cost_of_transport": sum(cots) / len(cots) if cots else None, "conditions_with_cot": len(cots)}


def _fmt(value, digits=2, percent=False):
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{100 * value:.0f} %" if percent else f"{value:.{digits}f}"


def _ordered(conditions: Dict) -> List[str]:
    """Condition names in `CONDITIONS` order (robustness.json, strict JSON with sorted keys, loses the order)."""
    return [n for n in CONDITIONS if n in conditions] + sorted(n for n in conditions if n not in CONDITIONS)


def markdown(results: List[Dict]) -> str:
    """Per policy: a row per condition (goals, falls, CoT [95 %], |yaw|), then the summary line."""
    lines = []
    for r in results:
        lines += [f"### {r['label']}", "",
                  "| condition | reached goal | fell | CoT [95 %] (episodes) | max abs yaw (rad) |", "|---|---|---|---|---|"]
        for name in _ordered(r["conditions"]):
            c = r["conditions"][name]
            s, ci = c["summary"], c["ci95"]
            cot = statistics.format_interval({"mean": s["cost_of_transport"]["mean"], **ci["cost_of_transport"]}, 2)
            lines.append(f"| {name} | {_fmt(s['success']['mean'], percent=True)} | "
                         f"{_fmt(s['fallen']['mean'], percent=True)} | {cot} ({s['cost_of_transport']['episodes']}) | "
                         f"{_fmt(s['max_abs_yaw']['mean'], 3)} |")
        m = r["summary"]
        lines += ["", f"**Summary:** worst condition {m['worst_condition']} "
                  f"({_fmt(m['worst_success'], percent=True)} of the goals); mean goal rate "
                  f"{_fmt(m['mean_success'], percent=True)}; mean CoT over {m['conditions_with_cot']} conditions "
                  f"{_fmt(m['mean_cost_of_transport'])}.", ""]
    return "\n".join(lines)


def summary_table(results: List[Dict]) -> str:
    """One row per policy: the goal rate under each condition, then the worst one and the mean CoT."""
    names = _ordered(results[0]["conditions"])
    lines = ["| policy | " + " | ".join(names) + " | worst | mean CoT |", "|---|" + "---|" * (len(names) + 2)]
    for r in results:
        cells = [_fmt(r["conditions"][n]["summary"]["success"]["mean"], percent=True) for n in names]
        m = r["summary"]
        lines.append(f"| {r['label']} | " + " | ".join(cells) +
                     f" | {m['worst_condition']} {_fmt(m['worst_success'], percent=True)} | "
                     f"{_fmt(m['mean_cost_of_transport'])} |")
    return "\n".join(lines)


def write_reports(results: List[Dict], output_dir: str, command: str) -> None:
    """robustness.json (strict JSON, written atomically) and robustness.md in `output_dir`."""
    from laelaps_dmc.learning import checkpoints
    os.makedirs(output_dir, exist_ok=True)
    json.dumps(results, allow_nan=False)  # a NaN never reaches the report
    checkpoints.write_json(os.path.join(output_dir, "robustness.json"), results)
    first = next(iter(results[0]["conditions"].values()))
    seeds = first["seeds"]
    text = (f"# The robustness benchmark\n\nReproduce with `{command}`.\n\n{len(seeds)} deterministic episodes per "
            f"condition and policy (seeds {seeds[0]}-{seeds[-1]}); CoT cells: mean [95 % bootstrap interval], with "
            "the number of episodes in which the robot moved forward.\n\n## Goal rate per condition\n\n"
            f"{summary_table(results)}\n\n## Per policy\n\n{markdown(results)}")
    checkpoints.atomic_write_bytes(os.path.join(output_dir, "robustness.md"), lambda f: f.write(text.encode()))


def run_command(evaluate_fn, f, specs: Sequence[str], labels: Sequence[str], command: str) -> int:
    """`evaluate --suite robustness` on parsed flags: the benchmark's protocol for every flag not given."""
    from laelaps_dmc import cli
    try:
        conditions = check_conditions([c.strip() for c in f.conditions or []])
    except ValueError as e:
        raise cli.FlagError(f"--conditions: {e}") from None
    given = {k: getattr(f, k) for k in DEFAULTS if f[k].present}
    protocol = {**DEFAULTS, **given}
    if protocol["replicates"] > 1 and not protocol["perturbation"]:
        raise cli.FlagError(f"--replicates={protocol['replicates']} needs --perturbation > 0 (unperturbed replicates "
                            "are the same episode)")
    task_kwargs = cli.json_dict("task_kwargs", f.task_kwargs)  # a FlagError of its own when not a JSON object
    try:
        task_kwargs = check_task_kwargs(task_kwargs, conditions)
    except ValueError as e:
        raise cli.FlagError(f"--task_kwargs: {e}") from None
    results = run_suite(evaluate_fn, specs, labels, conditions, protocol["episodes"], protocol["seed"], protocol["replicates"],
                        protocol["perturbation"] if protocol["replicates"] > 1 else 0.0, f.num_workers, f.progress,
                        f.bootstrap_resamples, f.bootstrap_seed, task_kwargs=task_kwargs)
    print(summary_table(results))
    for r in results:
        m = r["summary"]
        print(f"{r['label']}: worst condition {m['worst_condition']} ({_fmt(m['worst_success'], percent=True)} of "
              f"the goals), mean CoT {_fmt(m['mean_cost_of_transport'])}")
    if f.output_dir:
        write_reports(results, f.output_dir, command)
        print(f"wrote {f.output_dir}/robustness.md, robustness.json")
    return 0
