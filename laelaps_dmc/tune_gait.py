"""Tune a constant gait: CMA-ES over constant actions, minimising the mean Cost of Transport over seeded episodes.

    python -m laelaps_dmc.tune_gait --task trot_energy --output agents/tuned_gait/gait.json

A constant action (eq. 10: the ellipse centre (x0, y0) and horizontal radius a of every leg, held for the whole
episode) is the simplest controller the planner of eqs. (3)-(5) can run, and the bar any learner must beat. The
search space is `--space`:

  * `same`     - one (x0, y0, a) on all four legs (3 numbers);
  * `diagonal` - one (x0, y0, a) per diagonal pair, RF+LH and RH+LF (6 numbers);
  * `leg`      - one (x0, y0, a) per leg (12 numbers).

On `trot_energy_gains` (whose action ends in the PV gains Kp, Kv of the hips and of the knees) the search adds those
four numbers, within `controller.GAIN_LOWER` / `GAIN_UPPER`, started at `--start_gains` (default: the task's
configured gains): `--space same` searches 7 numbers, the constant baseline a gains-learning agent must beat. With
the task argument `phase_gains` (`--task_kwargs '{"phase_gains": true}'`) the action carries a stance set and a swing
set of the four gains, and the search 8 (`--start_gains` four numbers for both sets, or eight: stance, then swing).

Each candidate runs `--episodes` episodes with the seeds `--episode_seed`, `--episode_seed` + 1, ... (the seed sets
the small initial yaw). The cost of a candidate is the mean over its episodes of

  * CoT = E_tot / (m g dx) (paper section 3.1) if the episode reached the goal;
  * `--failure_cost` x (2 - min(dx, goal) / goal) otherwise (a fall, leaving the track or the time limit): always
    above `--failure_cost`, and lower the further the robot got, so CMA-ES still sees a slope among failures.

With `--no_torque_limit` an episode in which any motor is at its torque limit on a control tick after the first
gait cycle (`TaskConfig.steady_tick`: the standing start saturates the motors at any gains) counts as failed too,
whatever its distance: the search then finds the best constant that never clips in its steady trot (issue 27's
"no torque limit hit"). Each episode's record carries the task's count (`steady_torque_limit_ticks`, the one
behind its `torque_limit_share` metric).

The optimiser is CMA-ES from the `cma` package in coordinates scaled to [0, 1] per action bound (so one `--sigma0`
suits all parameters), seeded by `--seed`: the same flags give the same search.

Resumable: every evaluated candidate is appended to `--evaluations` (JSON lines, one per candidate, with its
per-episode results), and `--output` is rewritten atomically after every generation with the best gait so far.
Rerunning the same command replays the search from that file (CMA-ES's samples are deterministic for a seed) and
simulates only the candidates it has not seen, so a killed search continues where it stopped.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import sys
import time
from typing import Dict, List, Optional, Sequence

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from absl import flags  # noqa: E402

from laelaps_dmc import cli, suite  # noqa: E402
from laelaps_dmc.env import metrics
from laelaps_dmc.env.robot import LEGS  # noqa: E402
from laelaps_dmc.control.controller import (ACTION_LOWER_PER_LEG, ACTION_UPPER_PER_LEG, GAIN_LOWER,  # noqa: E402
                                            GAIN_UPPER, LEG_GROUPS, expand_groups)

#: Legs (indices into LEGS = RF, RH, LF, LH) that share one (x0, y0, a) in each search space: the task argument
#: `leg_groups`' groupings (`controller.LEG_GROUPS`), so a gait searched in one can be learned in it.
SPACES = LEG_GROUPS
PARAMS = ("x0", "y0", "a")

def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    flags.DEFINE_string("task", "trot_energy", "task name (laelaps_dmc.suite)", flag_values=fv)
    flags.DEFINE_string("task_kwargs", "{}", "JSON object of task arguments, e.g. '{\"time_limit\": 10.0}'",
                        flag_values=fv)
    flags.DEFINE_string("output", "agents/tuned_gait/gait.json", "the tuned gait JSON (rewritten after every "
                        "generation with the best so far)", flag_values=fv)
    flags.DEFINE_string("evaluations", None, "JSON-lines log of every evaluated candidate; rerunning resumes from it "
                        "(default: <output without .json>_evaluations.jsonl)", flag_values=fv)
    flags.DEFINE_enum("space", "same", list(SPACES), "which legs share one (x0, y0, a)", flag_values=fv)
    flags.DEFINE_integer("episodes", 5, "seeded episodes per candidate", flag_values=fv)
    flags.DEFINE_integer("episode_seed", 0, "seed of the first episode (episodes use episode_seed, +1, ...)",
                         flag_values=fv)
    flags.DEFINE_integer("popsize", 8, "CMA-ES population size (candidates per generation)", flag_values=fv)
    flags.DEFINE_integer("generations", 20, "CMA-ES generations (stops earlier if CMA-ES converges)", flag_values=fv)
    flags.DEFINE_float("sigma0", 0.2, "initial CMA-ES step size, in units of each parameter's bound range",
                       flag_values=fv)
    flags.DEFINE_list("start", ["-0.04", "-0.52", "0.06"], "initial mean (x0, y0, a) [m], used for every leg group",
                      flag_values=fv)
    flags.DEFINE_list("start_gains", [], "on trot_energy_gains: initial mean Kp_hip,Kv_hip,Kp_knee,Kv_knee "
                      "[N m/rad, N m s/rad] (default: the task's kp, kv)", flag_values=fv)
    flags.DEFINE_float("failure_cost", 5.0, "cost of an episode that misses the goal is failure_cost * "
                       "(2 - progress), progress = min(dx, goal) / goal in [0, 1]", flag_values=fv)
    flags.DEFINE_integer("seed", 0, "CMA-ES seed", flag_values=fv)
    flags.DEFINE_boolean("no_torque_limit", False, "count an episode with a motor at its torque limit after the "
                         "first gait cycle as failed (the best constant that never clips)", flag_values=fv)
    flags.DEFINE_integer("num_workers", 1, "processes that run episodes in parallel (results do not depend on it)",
                         flag_values=fv)
    flags.DEFINE_integer("runners_up", 5, "how many runners-up to print and store", flag_values=fv)
    flags.DEFINE_boolean("progress", True, "show a tqdm progress bar over episodes", flag_values=fv)


# ------------------------------------------------------------------------------------------ search parametrisation


def expand(params: np.ndarray, space: str, gains: int = 0) -> np.ndarray:
    """The action from a search vector of `space`: 12 numbers (x0, y0, a per leg in RF, RH, LF, LH order) [m],
    then with `gains` (the number of gain sets: 1, or 2 with `phase_gains`) the search vector's last four per set
    (Kp, Kv of the hips, Kp, Kv of the knees)."""
    groups = SPACES[space]
    params = np.asarray(params, float)
    action = expand_groups(params[:3 * len(groups)], groups)
    return np.concatenate([action, params[3 * len(groups):]]) if gains else action


def _bounds(space: str, gains: int, gain_upper=None):
    n, sets = len(SPACES[space]), int(gains)
    lo, hi = np.tile(ACTION_LOWER_PER_LEG, n), np.tile(ACTION_UPPER_PER_LEG, n)
    upper = GAIN_UPPER if gain_upper is None else np.asarray(gain_upper, float)
    upper = upper if len(upper) == 4 * sets else np.tile(upper, sets)  # one box for every set, or one per set
    return np.concatenate([lo, np.tile(GAIN_LOWER, sets)]), np.concatenate([hi, upper])


def to_unit(params: np.ndarray, space: str, gains: int = 0, gain_upper=None) -> np.ndarray:
    """Physical [m; gains in N m/rad, N m s/rad] -> the [0, 1] coordinates CMA-ES works in (per action bound; the
    gains' upper edges `gain_upper`, the task argument, where the task has it, or one 4-number box per set;
    `gains` gain sets, 0-2)."""
    lo, hi = _bounds(space, gains, gain_upper)
    return (np.asarray(params, float) - lo) / (hi - lo)


def from_unit(z: np.ndarray, space: str, gains: int = 0, gain_upper=None) -> np.ndarray:
    """[0, 1] coordinates -> physical parameters, clipped to the action bounds."""
    lo, hi = _bounds(space, gains, gain_upper)
    return lo + np.clip(np.asarray(z, float), 0.0, 1.0) * (hi - lo)


# --------------------------------------------------------------------------------------------------- episodes


def run_episode(task: str, action: Sequence[float], seed: int, task_kwargs: Optional[dict] = None,
                count_limit_ticks: bool = False) -> Dict:
    """One episode of `task` (seed `seed`) under the constant `action`, run to its end (goal, fall, time limit).

    Returns plain data (`metrics.episode_record` names): distance [m], cost_of_transport (None when the robot did
    not move forward), speed [m/s], success, fallen, steps, max_abs_yaw [rad], energy_total [J]; with
    `count_limit_ticks` also steady_torque_limit_ticks (the task's `steady_limit_ticks`).
    """
    env = suite.load("laelaps", task, task_kwargs={"random": int(seed), **(task_kwargs or {})})
    action = np.asarray(action, float)
    timestep = env.reset()
    steps, episode_return = 0, 0.0
    while not timestep.last():
        timestep = env.step(action)
        steps += 1
        episode_return += float(timestep.reward)
    record = metrics.episode_record(env.task.metrics, episode_return, steps)
    keep = ("distance", "cost_of_transport", "speed", "success", "fallen", "steps", "max_abs_yaw", "energy_total")
    out = {"seed": int(seed), **{k: record[k] for k in keep}}
    if count_limit_ticks:
        out["steady_torque_limit_ticks"] = int(env.task.steady_limit_ticks)
    return out


def _run_episode_job(job):
    return run_episode(*job)


def episode_cost(episode: Dict, goal: float, failure_cost: float) -> float:
    """CoT if the episode reached the goal (and, where counted, never clipped in its steady trot), else
    failure_cost * (2 - progress) (see the module docstring)."""
    if episode["success"] and episode["cost_of_transport"] is not None \
            and not episode.get("steady_torque_limit_ticks"):
        return float(episode["cost_of_transport"])
    progress = min(max(episode["distance"], 0.0), goal) / goal
    return float(failure_cost * (2.0 - progress))


def summarise(action, episodes: List[Dict], goal: float, failure_cost: float) -> Dict:
    """A candidate's record: its action, per-episode results, cost (the search objective) and means."""
    cots = [e["cost_of_transport"] for e in episodes if e["success"] and e["cost_of_transport"] is not None]
    counted = [e["steady_torque_limit_ticks"] for e in episodes if "steady_torque_limit_ticks" in e]
    return {
        **({"steady_torque_limit_ticks": int(sum(counted))} if counted else {}),
        "action": [float(v) for v in action],
        "cost": float(np.mean([episode_cost(e, goal, failure_cost) for e in episodes])),
        "cost_of_transport": float(np.mean(cots)) if cots else None,  # over successful episodes only
        "cost_of_transport_episodes": len(cots),
        "success": float(np.mean([e["success"] for e in episodes])),
        "speed": float(np.mean([e["speed"] for e in episodes])),
        "episodes": episodes,
    }


# ---------------------------------------------------------------------------------------------- the search log


class EvaluationLog:
    """The JSON-lines log of evaluated candidates: line 1 the search config, then one candidate per line.

    Looking a candidate up by its exact action makes a rerun replay the search without simulating it again.
    """

    def __init__(self, path: str, config: Dict):
        self.path = path
        self.records: Dict[tuple, Dict] = {}
        if os.path.exists(path) and os.path.getsize(path) > 0:
            self._load(config)
        else:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            with open(path, "w") as f:
                f.write(json.dumps({"config": config}) + "\n")

    def _load(self, config: Dict):
        with open(self.path) as f:
            lines = f.read().splitlines()
        stored = json.loads(lines[0]).get("config") or {}
        # More generations extend the same search (CMA-ES samples do not depend on its iteration limit).
        diff = sorted(k for k in set(stored) | set(config) if k != "generations" and stored.get(k) != config.get(k))
        if diff:
            raise ValueError(f"{self.path} logs a search with other settings ({', '.join(diff)} differ); give "
                             "another --evaluations file or delete it to start over")
        for line in lines[1:]:
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                break  # the last line was cut short by a kill: simulate that candidate again
            self.records[tuple(record["action"])] = record

    def get(self, action) -> Optional[Dict]:
        return self.records.get(tuple(float(v) for v in action))

    def add(self, record: Dict):
        self.records[tuple(record["action"])] = record
        with open(self.path, "a") as f:
            f.write(json.dumps(record, allow_nan=False) + "\n")
            f.flush()
            os.fsync(f.fileno())


def write_json_atomic(path: str, data) -> None:
    """Writes strict JSON to `path` through a temporary file and a rename, so a kill never leaves half a file."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1, allow_nan=False)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# ------------------------------------------------------------------------------------------------------ search


def ranked(records, k: int) -> List[Dict]:
    """The `k` lowest-cost candidates (ties broken by the order they were evaluated)."""
    return sorted(records, key=lambda r: r["cost"])[:k]


def gait_document(best: Dict, runners_up: List[Dict], config: Dict, stats: Dict) -> Dict:
    """The `--output` JSON: the best gait, its search episodes' results and how the search ran."""
    return {
        "action": best["action"],
        "task": config["task"],
        "episodes": best["episodes"],
        "cost_of_transport": best["cost_of_transport"],
        "cost_of_transport_episodes": best["cost_of_transport_episodes"],
        "success": best["success"],
        "speed": best["speed"],
        "cost": best["cost"],
        "search": {**config, **stats,
                   "runners_up": [{k: r[k] for k in ("action", "cost", "cost_of_transport", "success", "speed")}
                                  for r in runners_up]},
        "note": "cost_of_transport is the mean over the episodes that reached the goal (null if none did); "
                "episodes are the search's own seeds, evaluate the gait on other seeds before comparing it",
    }


def _evaluate_generation(candidates, config, log, pool, bar) -> List[Dict]:
    """Records of `candidates` (physical actions): from the log when known, else simulated (in `pool` if given)."""
    todo = [a for a in candidates if log.get(a) is None]
    jobs = [(config["task"], a.tolist(), s, config["task_kwargs"], bool(config.get("no_torque_limit")))
            for a in todo for s in config["seeds"]]
    if bar is not None:
        bar.update(len(candidates) * len(config["seeds"]) - len(jobs))
    mapper = pool.imap if pool is not None else map
    n = len(config["seeds"])
    results = []
    t0 = time.time()
    for result in mapper(_run_episode_job, jobs):  # in job order: a candidate's n episodes arrive together
        results.append(result)
        if bar is not None:
            bar.update(1)
        if len(results) == n:  # log each candidate as soon as it is done, so a kill loses at most one
            action = todo.pop(0)
            record = summarise(action, results, config["goal_distance"], config["failure_cost"])
            log.add({**record, "wall_clock_s": round(time.time() - t0, 2)})
            results, t0 = [], time.time()
    return [log.get(a) for a in candidates]


def search(config: Dict, log: EvaluationLog, output: str, num_workers: int = 1, progress: bool = True,
           runners_up: int = 5) -> Dict:
    """CMA-ES over the [0, 1]-scaled constant-action space; writes `output` after every generation."""
    import cma
    from tqdm.auto import tqdm

    space, gains = config["space"], len(config.get("start_gains", [])) // 4  # gain sets: 0, 1, or 2 (phase_gains)
    task_kwargs = config.get("task_kwargs") or {}
    upper = task_kwargs.get("gain_upper")  # the task's narrower gain box: the search's too
    if gains == 2 and task_kwargs.get("swing_gain_upper") is not None:  # and the swing set's own
        upper = np.concatenate([GAIN_UPPER if upper is None else np.asarray(upper, float),
                                np.asarray(task_kwargs["swing_gain_upper"], float)])
    start = np.clip(to_unit(np.concatenate([np.tile(config["start"], len(SPACES[space])),
                                            config.get("start_gains", [])]), space, gains, upper), 0.0, 1.0)
    # cma reads seed 0 as "seed from the clock": shift by one so every --seed is reproducible.
    es = cma.CMAEvolutionStrategy(start, config["sigma0"], {
        "seed": config["seed"] + 1, "popsize": config["popsize"], "bounds": [0.0, 1.0],
        "maxiter": config["generations"], "verbose": -9})
    total = config["generations"] * config["popsize"] * len(config["seeds"])
    bar = tqdm(total=total, unit="episode", desc="tune_gait", disable=not progress)
    pool = multiprocessing.get_context("spawn").Pool(num_workers) if num_workers > 1 else None
    t0 = time.time()
    generation = 0
    try:
        while not es.stop():
            z = es.ask()
            candidates = [expand(from_unit(zi, space, gains, upper), space, gains) for zi in z]
            records = _evaluate_generation(candidates, config, log, pool, bar)
            es.tell(z, [r["cost"] for r in records])
            generation += 1
            top = ranked(log.records.values(), runners_up + 1)
            bar.set_postfix(best_cost=f"{top[0]['cost']:.3f}", success=f"{top[0]['success']:.0%}")
            stats = {"generations_run": generation, "evaluations": len(log.records),
                     "episodes_simulated": len(log.records) * len(config["seeds"]),
                     "cma_stop": {k: str(v) for k, v in es.stop().items()},
                     "wall_clock_s_this_run": round(time.time() - t0, 1),
                     "wall_clock_s_all_runs": round(sum(r.get("wall_clock_s", 0.0) for r in log.records.values()),
                                                    1)}
            write_json_atomic(output, gait_document(top[0], top[1:], config, stats))
    finally:
        bar.close()
        if pool is not None:
            pool.close()
            pool.join()
    with open(output) as f:
        return json.load(f)


def format_table(records: List[Dict], space: str) -> str:
    """The best gait and the runners-up, one row each, the action shown per leg group."""
    groups = ["+".join(LEGS[i] for i in g) for g in SPACES[space]]
    head = "rank  cost   CoT    success  speed(m/s)  " + "  ".join(f"{g} (x0, y0, a)" for g in groups)
    rows = [head]
    for i, r in enumerate(records):
        a = np.asarray(r["action"][:12]).reshape(4, 3)
        cot = "  n/a" if r["cost_of_transport"] is None else f"{r['cost_of_transport']:.3f}"
        vals = "  ".join("({:+.4f}, {:+.4f}, {:.4f})".format(*a[g[0]]) for g in SPACES[space])
        if len(r["action"]) in (16, 20):
            vals += "  gains (Kp, Kv hip; Kp, Kv knee) ({:.0f}, {:.1f}; {:.0f}, {:.1f})".format(*r["action"][12:16])
        if len(r["action"]) == 20:
            vals += " swing ({:.0f}, {:.1f}; {:.0f}, {:.1f})".format(*r["action"][16:])
        rows.append(f"{i:>4}  {r['cost']:.3f}  {cot}  {r['success']:>6.0%}   {r['speed']:.3f}       {vals}")
    return "\n".join(rows)


# --------------------------------------------------------------------------------------------------------- CLI


def check_flags(f) -> None:
    """Refuses impossible flag values with a message naming the flag, the value and what is allowed."""
    tasks = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
    cli.check(f.task in tasks, "task", f.task, f"one of {list(tasks)}")
    cli.check(f.episodes >= 1, "episodes", f.episodes, "an integer >= 1")
    cli.check(f.popsize >= 2, "popsize", f.popsize, "an integer >= 2 (CMA-ES ranks at least two samples)")
    cli.check(f.generations >= 1, "generations", f.generations, "an integer >= 1")
    cli.check(0 < f.sigma0 <= 1, "sigma0", f.sigma0, "a number in (0, 1] (a fraction of each bound range)")
    cli.check(f.failure_cost > 0, "failure_cost", f.failure_cost, "a number > 0")
    cli.check(f.seed >= 0, "seed", f.seed, "an integer >= 0")
    cli.check(f.num_workers >= 1, "num_workers", f.num_workers, "an integer >= 1")
    cli.check(f.runners_up >= 0, "runners_up", f.runners_up, "an integer >= 0")
    cli.check(f.output.endswith(".json"), "output", f.output, "a path ending in .json")
    try:
        start = np.array([float(v) for v in f.start])
    except ValueError:
        start = np.array([np.nan])
    bounds = f"three numbers x0,y0,a [m] within {ACTION_LOWER_PER_LEG.tolist()} .. {ACTION_UPPER_PER_LEG.tolist()}"
    cli.check(start.shape == (3,) and bool(np.all((start >= ACTION_LOWER_PER_LEG) & (start <= ACTION_UPPER_PER_LEG))),
              "start", ",".join(f.start), bounds)
    if f.start_gains:
        cli.check(_has_gains(f.task), "start_gains", ",".join(f.start_gains),
                  "empty: the task's action has no gains (only trot_energy_gains has)")
        try:
            gains = np.array([float(v) for v in f.start_gains])
        except ValueError:
            gains = np.array([np.nan])
        phase = bool(cli.json_dict("task_kwargs", f.task_kwargs).get("phase_gains"))
        allowed = ((4,), (8,)) if phase else ((4,),)
        sets = gains.reshape(-1, 4) if gains.size in (4, 8) else gains
        cli.check(gains.shape in allowed and bool(np.all((sets >= GAIN_LOWER) & (sets <= GAIN_UPPER))),
                  "start_gains", ",".join(f.start_gains),
                  f"four numbers within {GAIN_LOWER.tolist()} .. {GAIN_UPPER.tolist()}" +
                  (" (both phases), or eight: the stance set, then the swing set" if phase else ""))


def _has_gains(task: str) -> bool:
    """Whether the task's action ends in the four PV gains (16 numbers)."""
    return suite.build_task(task).action_spec(None).shape == (16,)


def _start_gains(f, task_kwargs: Dict) -> List[float]:
    """The search's start gains: 4 numbers, or 8 (stance, then swing) with `phase_gains`."""
    if f.start_gains:
        gains = [float(v) for v in f.start_gains]
    else:
        config = suite.build_task(f.task, **task_kwargs).config
        (kp_hip, kp_knee), (kv_hip, kv_knee) = config.kp, config.kv
        gains = [float(kp_hip), float(kv_hip), float(kp_knee), float(kv_knee)]
    return gains * 2 if task_kwargs.get("phase_gains") and len(gains) == 4 else gains


def _goal_distance(task: str, task_kwargs: Dict) -> float:
    return float(suite.build_task(task, **task_kwargs).config.goal_distance)


def search_config(f) -> Dict:
    """Everything that determines the search's results (the evaluation log refuses to mix two configs)."""
    task_kwargs = cli.json_dict("task_kwargs", f.task_kwargs)
    return {"optimiser": "CMA-ES (cma package)", "task": f.task, "task_kwargs": task_kwargs, "space": f.space,
            "seeds": list(range(f.episode_seed, f.episode_seed + f.episodes)), "popsize": f.popsize,
            "generations": f.generations, "sigma0": f.sigma0, "start": [float(v) for v in f.start],
            "failure_cost": f.failure_cost, "seed": f.seed, "goal_distance": _goal_distance(f.task, task_kwargs),
            # Only a gains search has the key, so the logs of gait-only searches keep resuming (the same for the
            # torque-limit constraint).
            **({"start_gains": _start_gains(f, task_kwargs)} if _has_gains(f.task) else {}),
            **({"no_torque_limit": True} if f.no_torque_limit else {})}


def run(f) -> int:
    """The tool on parsed flag values `f`: search, print the best gait and the runners-up, write `--output`."""
    check_flags(f)
    config = search_config(f)
    evaluations = f.evaluations or os.path.splitext(f.output)[0] + "_evaluations.jsonl"
    log = EvaluationLog(evaluations, config)
    if log.records:
        print(f"resuming: {len(log.records)} candidates already in {evaluations}", file=sys.stderr)
    t0 = time.time()
    gait = search(config, log, f.output, f.num_workers, f.progress, f.runners_up)
    top = ranked(log.records.values(), f.runners_up + 1)
    print(format_table(top, f.space))
    what = "12 gait numbers, RF RH LF LH" + {16: ", then the 4 gains", 20: ", then the 4 stance and 4 swing gains"}.get(
        len(gait["action"]), "")
    print(f"best action ({what}): {json.dumps([round(v, 5) for v in gait['action']])}")
    print(f"{len(log.records)} candidates, {len(log.records) * len(config['seeds'])} episodes; "
          f"{time.time() - t0:.0f} s in this run; wrote {f.output}")
    return 0


if __name__ == "__main__":
    cli.run_tool(define_flags, run)
