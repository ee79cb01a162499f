"""Evaluate policies on a trotting task: means over seeded episodes with 95 % bootstrap intervals, and the plots of
the paper's section 4.

    python -m laelaps_dmc.evaluate \
        --policy nominal,constant:agents/tuned_gait/gait.json,agents/trot_energy/policy.pt \
        --output_dir reports/trot_energy

Policies (`--policy`, comma-separated): `nominal` (the task's constant action), `random` (uniform, seeded per
episode), `constant:PATH.json` (the "action" of a JSON file such as `tune_gait`'s output), a trained `policy.pt`
or its ONNX export (`PATH.onnx`, run in onnxruntime as on the robot).
Every entry is checked before the first episode runs.

Protocol: each policy runs `--episodes` (10) deterministic episodes with the seeds `--seed`, `--seed` + 1, ... (the
seed sets the initial yaw; the default 100 keeps clear of `tune_gait`'s search seeds 0-4) to their end (fall, goal
or time limit). `--num_workers` runs episodes in parallel processes; every episode builds its own environment from
its seed, so the results equal the serial ones. Single episodes are chaotic (trajectories of one policy from two
CPUs part by micrometres and then diverge), so the report gives, per metric, the mean over the episodes and a 95 %
percentile-bootstrap interval of the mean (`laelaps_dmc.statistics`, seeded by `--bootstrap_seed`).

Outputs (`--output_dir`): `report.json`, a list with one entry per policy:

    {"label": unique name (the file's directory for a policy.pt), "policy": the spec, "task", "seeds",
     "episodes": [per-episode records: return, steps, distance, cost_of_transport, energy_total, ..., max_abs_yaw,
                  lateral_position, success, fallen, and a "trace" of per-step values for the plots],
     "summary": {metric: {"mean": ..., "episodes": how many episodes the mean covers}},
     "ci95": {metric: {"low": ..., "high": ...}}, "conventions": {...}}

strict JSON (no NaN or Infinity). The Cost of Transport CoT = E_tot / (m g dx) is undefined when an episode's net
forward distance dx is <= 0: that episode's `cost_of_transport` is `null` ("the robot did not move forward"), and the
CoT mean and interval skip it (`summary.cost_of_transport.episodes` says how many episodes they cover). `report.md`
holds the table and `evaluation.png` the energy per agent step (paper Fig. 5), the CoM trajectory from the top and
the yaw (Fig. 6), the ellipse centres and radii a (Fig. 7) and the CoT with its interval (Fig. 8b).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shlex
from typing import Dict, List, Optional, Sequence

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from absl import flags  # noqa: E402

from laelaps_dmc import cli, statistics, suite, versions  # noqa: E402
from laelaps_dmc.env import metrics
from laelaps_dmc.learning import policy as policy_lib  # noqa: E402
from laelaps_dmc.env.robot import LEGS, quat_to_rpy  # noqa: E402
from laelaps_dmc.rollout import rollout  # noqa: E402

#: The protocol of every published number (README, agents/, docs/results.md): 20 seeds x 3 perturbed replicates.
#: Why (BUILD_NOTES, "Numbers that reproduce on another machine"): one episode's outcome depends on last-bit
#: differences between CPUs, so a published interval must already span the branches another machine may take.
PUBLISHED = {"episodes": 20, "seed": 100, "replicates": 3, "perturbation": 1e-6}
#: Per-episode metrics that get a mean and an interval (success / fallen: the rates).
SUMMARY_KEYS = metrics.EPISODE_KEYS
CONVENTIONS = {
    "cost_of_transport": "E_tot / (m g distance); null where the robot did not move forward (distance <= 0 m), "
                         "where the CoT is undefined; CoT means and intervals skip those episodes",
    "summary": "mean over the episodes; 'episodes' counts the episodes the mean covers",
    "ci95": "95 % percentile-bootstrap interval of the mean (seeded, deterministic); with replicates, a cluster "
            "bootstrap that resamples whole seeds",
    "replicates": "each seed is run this many times, from initial states perturbed by N(0, perturbation^2) in the "
                  "trunk height [m] and yaw [rad]: the chaotic branches a last-bit difference between machines picks",
    "success": "the episode reached the task's goal distance; its mean is the success rate",
    "fallen": "the episode ended in a fall or off the track; its mean is the fall rate",
    "units": "SI: m, m/s, J, rad; CoT and return dimensionless",
}


# ---------------------------------------------------------------------------------------------------- episodes


def _free_joint_qposadr(physics) -> int:
    model = physics.model
    free = [j for j in range(model.njnt) if model.jnt_type[j] == 0]  # mjJNT_FREE
    return int(model.jnt_qposadr[free[0]])


def episode_trace(env, result) -> Dict:
    """Per-step values for the plots: time [s], trunk (x, y) [m], yaw [rad], actions [m] as the planner took them
    (clipped, a grouped action expanded to one (x0, y0, a) per leg: `Trot.validate_action`), step energies [J]."""
    adr = _free_joint_qposadr(env.physics)
    return {
        "time": result.times.tolist(),
        "trunk_xy": result.qpos[:, adr:adr + 2].tolist(),
        "yaw": quat_to_rpy(result.qpos[:, adr + 3:adr + 7])[:, 2].tolist(),
        "actions": [env.task.validate_action(a).tolist() for a in result.actions],
        "energy_mechanical": [float(m["step_energy_mechanical"]) for m in result.metrics],
        "energy_electrical": [float(m["step_energy_electrical"]) for m in result.metrics],
    }


def perturbation_seed(seed: int, replicate: int) -> int:
    """The seed of replicate `replicate` of episode seed `seed`'s initial-state perturbation (a distinct stream each)."""
    return int(np.random.SeedSequence([int(seed), int(replicate)]).generate_state(1)[0])


def run_episode(task: str, policy_spec, seed: int, task_kwargs: Optional[dict] = None, replicate: int = 0,
                perturbation: float = 0.0) -> Dict:
    """One deterministic episode of `task` with seed `seed`, run to its end: the episode record and its trace.

    With `perturbation` > 0 the initial trunk height [m] and yaw [rad] get a N(0, perturbation^2) offset drawn from
    the stream `perturbation_seed(seed, replicate)`; the seed's initial yaw and goal stay the same.
    """
    kwargs = {"random": int(seed), **(task_kwargs or {})}
    if perturbation:
        kwargs.update(init_perturbation=float(perturbation),
                      init_perturbation_seed=perturbation_seed(seed, replicate))
    env = suite.load("laelaps", task, task_kwargs=kwargs)
    policy = policy_lib.make_policy(policy_spec, env, seed=int(seed))
    result = rollout(env, policy, seconds=None)
    record = metrics.episode_record(env.task.metrics, float(np.sum(result.rewards)), len(result.rewards))
    return {"seed": int(seed), "replicate": int(replicate), **record, "trace": episode_trace(env, result)}


def _quiet_worker():
    """Workers load the policy again: the main process has already said a version mismatch once."""
    import warnings
    warnings.simplefilter("ignore", versions.VersionMismatchWarning)


def version_note(policy_spec) -> Optional[str]:
    """The one-line version mismatch of a policy.pt spec (None: none, or not a policy file)."""
    spec = str(policy_spec)
    if spec in policy_lib.NAMED_POLICIES or spec.startswith(policy_lib.CONSTANT_PREFIX) or \
            spec.endswith(policy_lib.ONNX_SUFFIX):
        return None
    return versions.version_mismatch(getattr(policy_lib.load_policy(spec), "versions", None), spec)


def _run_episode_job(job):
    return run_episode(*job)


def run_episodes(jobs: List[tuple], num_workers: int = 1, progress: bool = False, label: str = "") -> List[Dict]:
    """`run_episode(*job)` for every job, in order; `num_workers` > 1 uses that many spawned processes.

    `progress` draws a bar over the episodes (tqdm, on stderr)."""
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), desc=label or "episodes", unit="episode", disable=not progress, leave=False)
    try:
        if num_workers <= 1 or len(jobs) <= 1:
            out = []
            for job in jobs:
                out.append(_run_episode_job(job))
                bar.update()
            return out
        with multiprocessing.get_context("spawn").Pool(min(num_workers, len(jobs)), _quiet_worker) as pool:
            out = []
            for result in pool.imap(_run_episode_job, jobs, chunksize=1):  # in job order
                out.append(result)
                bar.update()
            return out
    finally:
        bar.close()


# ----------------------------------------------------------------------------------------------------- summary


def summarise(episodes: List[Dict], confidence: float = 0.95, resamples: int = statistics.DEFAULT_RESAMPLES,
              seed: int = 0) -> tuple:
    """(summary, ci) over the episode records: per metric the mean and episode count, and the bootstrap interval.

    Episodes that share a seed (replicates) are one cluster of the bootstrap (`statistics.clustered_mean_interval`);
    with one episode per seed this is the percentile bootstrap over the episodes. Undefined values (a None CoT) are
    left out of that metric's mean and interval.
    """
    by_seed: Dict[int, List[Dict]] = {}
    for e in episodes:
        by_seed.setdefault(e.get("seed", len(by_seed)), []).append(e)
    summary, ci = {}, {}
    for key in SUMMARY_KEYS:
        stats = statistics.clustered_mean_interval([[e[key] for e in group] for group in by_seed.values()],
                                                   confidence, resamples, seed)
        summary[key] = {"mean": stats["mean"], "episodes": stats["n"]}
        ci[key] = {"low": stats["low"], "high": stats["high"]}
    return summary, ci


def _label_parts(spec: str) -> tuple:
    """(prefix, path parts) of a policy file spec: `runs/a/policy.pt` -> ("", ["runs", "a"]),
    `constant:agents/g/gait.json` -> ("constant:", ["agents", "g", "gait"])."""
    prefix = policy_lib.CONSTANT_PREFIX if spec.startswith(policy_lib.CONSTANT_PREFIX) else ""
    parts = [p for p in os.path.normpath(spec[len(prefix):]).split(os.sep) if p not in ("", ".")]
    if len(parts) > 1 and parts[-1] == "policy.pt":
        parts = parts[:-1]  # a run directory holds one policy.pt: its name says which run
    elif parts:
        parts[-1] = os.path.splitext(parts[-1])[0]
    return prefix, parts


def policy_labels(specs: Sequence[str]) -> List[str]:
    """Unique, readable labels: `nominal`, `random`; a policy.pt by its directory (`runs/a/policy.pt` -> `a`); a
    constant-action file by directory and stem (`constant:tuned_gait/gait`). Parent directories are added while two
    different files share a label; a spec given twice gets `#2`, `#3`, ...."""
    specs = [str(s) for s in specs]
    files = {s: _label_parts(s) for s in specs if s not in policy_lib.NAMED_POLICIES}
    depth = {s: 2 if prefix else 1 for s, (prefix, _) in files.items()}

    def label(s):
        if s not in files:
            return s
        prefix, parts = files[s]
        return prefix + "/".join(parts[-depth[s]:])

    while True:
        labels = {s: label(s) for s in specs}
        grow = [s for s in files if depth[s] < len(files[s][1]) and
                any(t != s and labels[t] == labels[s] for t in specs)]
        if not grow:
            break
        for s in grow:
            depth[s] += 1
    out, seen = [], {}
    for s in specs:
        seen[labels[s]] = seen.get(labels[s], 0) + 1
        out.append(labels[s] if seen[labels[s]] == 1 else f"{labels[s]}#{seen[labels[s]]}")
    return out


def evaluate(task: str, policy_spec, episodes: int = 10, seed: int = 100, task_kwargs: Optional[dict] = None,
             num_workers: int = 1, resamples: int = statistics.DEFAULT_RESAMPLES, bootstrap_seed: int = 0,
             label: Optional[str] = None, replicates: int = 1, perturbation: float = 0.0,
             progress: bool = False) -> Dict:
    """Evaluates one policy over `episodes` seeds (seed, seed + 1, ...), each run `replicates` times: one report entry.

    `replicates` > 1 needs `perturbation` > 0 (identical replicates would be one episode counted several times).
    """
    for name, value in (("episodes", episodes), ("replicates", replicates)):
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f"{name}={value!r} must be an integer >= 1")
    if not (isinstance(perturbation, (int, float)) and 0.0 <= perturbation <= 1e-3):
        raise ValueError(f"perturbation={perturbation!r} must be a standard deviation in [0, 1e-3] (m and rad)")
    if replicates > 1 and not perturbation:
        raise ValueError(f"replicates={replicates} needs perturbation > 0: unperturbed replicates are the same episode")
    seeds = list(range(int(seed), int(seed) + int(episodes)))
    jobs = [(task, policy_spec, s, task_kwargs, r, perturbation) for s in seeds for r in range(int(replicates))]
    runs = run_episodes(jobs, num_workers, progress=progress, label=label or str(policy_spec))
    summary, ci = summarise(runs, 0.95, resamples, bootstrap_seed)
    return {"label": label or str(policy_spec), "policy": str(policy_spec), "task": task, "seeds": seeds,
            "replicates": int(replicates), "perturbation": float(perturbation),
            "versions": versions.physics_versions(), "version_mismatch": version_note(policy_spec),
            "episodes": runs, "summary": summary, "ci95": ci, "conventions": CONVENTIONS}


def report_json(results: List[Dict]) -> str:
    """The report as strict JSON: raises ValueError if a NaN or an infinity slipped in."""
    return json.dumps(results, allow_nan=False)


# ------------------------------------------------------------------------------------------------------- plots


def plot(results: List[Dict], path: str, action_low=None, action_high=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401  (MaxNLocator for the ellipse-centre panel)

    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    (ax_en, ax_xy, ax_yaw), (ax_c, ax_a, ax_cot) = axes
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, res in enumerate(results):
        c = colours[i % len(colours)]
        tr = res["episodes"][0]["trace"]
        t = np.asarray(tr["time"])
        label = res["label"]
        ax_en.plot(t[1:], tr["energy_mechanical"], color=c, ls="-", label=f"{label}: E_act")
        ax_en.plot(t[1:], tr["energy_electrical"], color=c, ls="--", label=f"{label}: E_el")
        for j, ep in enumerate(res["episodes"]):
            xy = np.asarray(ep["trace"]["trunk_xy"])
            ax_xy.plot(xy[:, 0], xy[:, 1], color=c, alpha=1.0 if j == 0 else 0.3, label=label if j == 0 else None)
            ax_yaw.plot(ep["trace"]["time"], ep["trace"]["yaw"], color=c, alpha=1.0 if j == 0 else 0.3,
                        label=label if j == 0 else None)
        act = np.asarray(tr["actions"])[:, :12].reshape(-1, 4, 3)  # (x0, y0, a) per leg; gains tasks add 4
        for leg, marker in zip(range(4), "os^v"):
            ax_c.scatter(act[:, leg, 0], act[:, leg, 1], s=12, color=c, marker=marker,
                         label=f"{label} {LEGS[leg]}" if i == 0 or leg == 0 else None)
            ax_a.plot(t[:-1], act[:, leg, 2], color=c, alpha=0.7)
    if action_low is not None:
        lo, hi = np.asarray(action_low)[:3], np.asarray(action_high)[:3]  # the first leg's (or group's) box
        ax_c.add_patch(plt.Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, color="k"))
    # x0 spans a few millimetres at -0.1 m: few ticks, so their long labels do not run into each other
    ax_c.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(nbins=4))
    _plot_cot(ax_cot, results, colours)
    for ax, title, xl, yl in ((ax_en, "energy per agent step, first episode (Fig. 5)", "time [s]", "energy [J]"),
                              (ax_xy, "CoM trajectory, top view, all episodes (Fig. 6a)", "x [m]", "y [m]"),
                              (ax_yaw, "body yaw, all episodes (Fig. 6b)", "time [s]", "yaw [rad]"),
                              (ax_c, "ellipse centres (x0, y0), first episode (Fig. 7a)", "x0 [m]", "y0 [m]"),
                              (ax_a, "ellipse radius a, first episode (Fig. 7b)", "time [s]", "a [m]"),
                              (ax_cot, "Cost of Transport, mean and 95 % interval (Fig. 8b)", "", "CoT")):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
    ax_en.legend(fontsize=7)
    ax_xy.legend(fontsize=7)
    ax_c.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _plot_cot(ax, results, colours):
    """Bars of the mean CoT with the interval; a policy with no defined CoT gets no bar and an 'n/a' tick."""
    names, means, errs = [], [], [[], []]
    for r in results:
        s, ci = r["summary"]["cost_of_transport"], r["ci95"]["cost_of_transport"]
        defined = s["mean"] is not None
        names.append(f"{r['label']}\n({s['episodes']}/{len(r['episodes'])} ep.)" if defined else
                     f"{r['label']}\n(n/a)")
        means.append(s["mean"] if defined else 0.0)
        errs[0].append(s["mean"] - ci["low"] if defined else 0.0)
        errs[1].append(ci["high"] - s["mean"] if defined else 0.0)
    ax.bar(range(len(results)), means, yerr=errs, capsize=4, color=colours[:len(results)])
    ax.set_xticks(range(len(results)), names, rotation=15, fontsize=7)


# ------------------------------------------------------------------------------------------------------ tables


def _cell(summary, ci, key, digits=2, percent=False):
    return statistics.format_interval({"mean": summary[key]["mean"], **ci[key]}, digits, percent)


def markdown_table(results: List[Dict]) -> str:
    """Means with their 95 % intervals, one row per policy."""
    header = ("| policy | episodes | CoT (episodes) | distance (m) | speed (m/s) | reached goal | fell | "
              "E_act (J) | E_el (J) | max abs yaw (rad) | final y (m) | return |")
    rows = [header, "|" + "---|" * 12]
    for r in results:
        s, ci = r["summary"], r["ci95"]
        rows.append(
            f"| {r['label']} | {len(r['episodes'])} | {_cell(s, ci, 'cost_of_transport')} "
            f"({s['cost_of_transport']['episodes']}) | {_cell(s, ci, 'distance')} | {_cell(s, ci, 'speed', 3)} | "
            f"{_cell(s, ci, 'success', percent=True)} | {_cell(s, ci, 'fallen', percent=True)} | "
            f"{_cell(s, ci, 'energy_mechanical', 0)} | {_cell(s, ci, 'energy_electrical', 0)} | "
            f"{_cell(s, ci, 'max_abs_yaw', 3)} | {_cell(s, ci, 'lateral_position', 3)} | {_cell(s, ci, 'return', 1)} |")
    return "\n".join(rows)


def protocol_text(result: Dict) -> str:
    """One sentence: the seeds, the replicates and the interval of a report entry."""
    seeds, k = result["seeds"], int(result.get("replicates", 1))
    if k == 1:
        return (f"{len(seeds)} deterministic episodes per policy, seeds {seeds[0]}-{seeds[-1]}. Each cell: the mean "
                "over the episodes [95 % percentile-bootstrap interval of the mean].")
    return (f"{len(seeds) * k} episodes per policy: seeds {seeds[0]}-{seeds[-1]}, each from {k} initial states "
            f"perturbed by N(0, ({result['perturbation']:g})^2) in trunk height [m] and yaw [rad]. Each cell: the mean "
            "over the episodes [95 % cluster-bootstrap interval of the mean, resampling seeds].")


def report_markdown(results: List[Dict], task: str, command: str) -> str:
    return (f"# Evaluation on `{task}`\n\nReproduce with `{command}`.\n\n"
            f"{protocol_text(results[0])} CoT is undefined (null in report.json) "
            "for an episode in which the robot did not move forward; the CoT column says in brackets how many "
            f"episodes its mean covers.\n\n{markdown_table(results)}\n\n![evaluation](evaluation.png)\n")


# --------------------------------------------------------------------------------------------------------- CLI


def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    flags.DEFINE_string("task", "trot_energy", "task name (laelaps_dmc.suite)", flag_values=fv)
    flags.DEFINE_list("policy", ["nominal"], "policies: nominal, random, constant:PATH.json or policy.pt paths",
                      flag_values=fv)
    flags.DEFINE_integer("episodes", PUBLISHED["episodes"], "seeds per policy (seed, seed + 1, ...)", flag_values=fv)
    flags.DEFINE_integer("seed", 100, "seed of the first episode (episodes use seed, seed + 1, ...)", flag_values=fv)
    flags.DEFINE_integer("replicates", PUBLISHED["replicates"], "runs of each seed from perturbed initial states "
                         "(1: the seed's exact start only)", flag_values=fv)
    flags.DEFINE_float("perturbation", PUBLISHED["perturbation"], "standard deviation of the initial trunk height [m] "
                       "and yaw [rad] perturbation of the replicates (0 with --replicates 1: none)", flag_values=fv)
    flags.DEFINE_boolean("progress", True, "a progress bar over the episodes on stderr (--noprogress: none)",
                         flag_values=fv)
    flags.DEFINE_integer("num_workers", 1, "processes that run episodes in parallel (results equal the serial ones)",
                         flag_values=fv)
    flags.DEFINE_string("output_dir", None, "write report.md, report.json and evaluation.png here", flag_values=fv)
    flags.DEFINE_string("task_kwargs", "{}", "JSON object of task arguments, e.g. '{\"time_limit\": 10.0}'",
                        flag_values=fv)
    flags.DEFINE_integer("bootstrap_resamples", statistics.DEFAULT_RESAMPLES, "bootstrap resamples per interval",
                         flag_values=fv)
    flags.DEFINE_integer("bootstrap_seed", 0, "seed of the bootstrap resampling", flag_values=fv)
    flags.DEFINE_enum("suite", None, ["robustness"], "run a benchmark of conditions instead of --task "
                      "(laelaps_dmc/robustness.py: 10 episodes per condition unless --episodes is given)",
                      flag_values=fv)
    flags.DEFINE_list("conditions", [], "with --suite robustness: the conditions to run (default: all)",
                      flag_values=fv)


def check_flags(f) -> tuple:
    """Refuses impossible values and unloadable policies before any episode runs.

    Returns (specs, labels, task_kwargs, env): env is one environment of the task, for its action bounds.
    """
    tasks = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
    cli.check(f.task in tasks, "task", f.task, f"one of {list(tasks)}")
    cli.check(f.episodes >= 1, "episodes", f.episodes, "an integer >= 1")
    cli.check(f.replicates >= 1, "replicates", f.replicates, "an integer >= 1")
    cli.check(0.0 <= f.perturbation <= 1e-3, "perturbation", f.perturbation, "a standard deviation in [0, 1e-3]")
    cli.check(f.replicates == 1 or f.perturbation > 0, "perturbation", f.perturbation,
              f"> 0 with --replicates {f.replicates} (unperturbed replicates are the same episode)")
    cli.check(f.num_workers >= 1, "num_workers", f.num_workers, "an integer >= 1")
    cli.check(f.bootstrap_resamples >= 1, "bootstrap_resamples", f.bootstrap_resamples, "an integer >= 1")
    cli.check(f.output_dir is None or not os.path.isfile(f.output_dir), "output_dir", f.output_dir,
              "a directory (this is a file)")
    specs = [s.strip() for s in f.policy]
    cli.check(bool(specs) and all(specs), "policy", ",".join(f.policy), "comma-separated non-empty entries: nominal, "
              f"random, {policy_lib.CONSTANT_PREFIX}PATH.json or a policy.pt path")
    task_kwargs = cli.json_dict("task_kwargs", f.task_kwargs)
    env = suite.load("laelaps", f.task, task_kwargs=task_kwargs)  # builds the task: bad task_kwargs fail here
    for s in specs:
        try:
            # --task's arguments must fit a policy.pt's agent step, action and observation; the suite's conditions
            # take them from the policy (robustness.policy_task_kwargs), so its bounds are those of its own layout
            # (a gains policy's or gait's 16 numbers).
            own = policy_lib.interface_kwargs(s) if f.suite is not None else {}
            spec = (suite.load("laelaps", f.task, task_kwargs={**task_kwargs, **own}) if own else env).action_spec()
            policy_lib.check_policy_spec(s, spec.minimum, spec.maximum)
            if f.suite is None:
                policy_lib.check_interface(s, env.task.config, s)
        except (ValueError, FileNotFoundError) as e:
            raise cli.FlagError(f"--policy entry {s!r}: {e}") from None
    return specs, policy_labels(specs), task_kwargs, env


def command_line(f) -> str:
    """The command that reproduces a run: the flags given on the command line, shell-quoted."""
    given = sorted({f[name].name for name in f if f[name].present})
    return " ".join(["python -m laelaps_dmc.evaluate"] + [shlex.quote(f[name].serialize()) for name in given])


def run(f) -> int:
    """The tool on parsed flag values `f`."""
    specs, labels, task_kwargs, env = check_flags(f)
    if f.suite == "robustness":
        from laelaps_dmc import robustness
        return robustness.run_command(evaluate, f, specs, labels, command_line(f))
    results = [evaluate(f.task, s, f.episodes, f.seed, task_kwargs, f.num_workers, f.bootstrap_resamples,
                        f.bootstrap_seed, label=l, replicates=f.replicates,
                        perturbation=f.perturbation if f.replicates > 1 else 0.0, progress=f.progress)
               for s, l in zip(specs, labels)]
    print(markdown_table(results))
    if f.output_dir:
        os.makedirs(f.output_dir, exist_ok=True)
        text = report_json(results)
        spec = env.action_spec()
        plot(results, os.path.join(f.output_dir, "evaluation.png"), spec.minimum, spec.maximum)
        with open(os.path.join(f.output_dir, "report.json"), "w") as fh:
            fh.write(text + "\n")
        with open(os.path.join(f.output_dir, "report.md"), "w") as fh:
            fh.write(report_markdown(results, f.task, command_line(f)))
        print(f"wrote {f.output_dir}/report.md, report.json, evaluation.png")
    return 0


if __name__ == "__main__":
    cli.run_tool(define_flags, run)
