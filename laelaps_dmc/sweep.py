r"""Training campaigns on Ray Tune: one training run per (task, seed, w_en), each with its final evaluation, and a
results table: `python -m laelaps_dmc.sweep`.

    python -m laelaps_dmc.sweep --tasks trot,trot_energy --seeds 0,1 --total_steps 20000 --logdir sweeps/paper
    python -m laelaps_dmc.sweep --tasks trot_energy --w_en 0,3e-4,1e-3 --seeds 0,1 --logdir sweeps/w_en
    python -m laelaps_dmc.sweep --logdir sweeps/paper --resume            # continue a killed sweep
    python -m laelaps_dmc.sweep ... --address auto                        # on a running Ray cluster

Each trial is `laelaps_dmc.train.train` with the `RunConfig` that `python -m laelaps_dmc.train --task T --seed S
--algo A --preset P --task_kwargs ... --total_steps N --logdir DIR/trials/<task>_<algo>_seed<S>_wen<w>` would build
(--w_en values go into task_kwargs["w_en"]; without --w_en the task's own w_en applies and names the trial), run in a
child process that checkpoints when the trial is stopped. When training ends, the run's policy.pt (with
--final_policy best: its best_policy.pt, the best of train's own evaluations) is evaluated with
`laelaps_dmc.evaluate.evaluate` over `--eval_episodes` (10) seeded episodes from `--eval_seed` (100, away from the
training seeds) into `evaluation.json` (strict JSON) in the trial directory.

The trial directories are the sweep's state, not Ray's experiment files: `--resume` resumes every unfinished trial
from its own checkpoint.pt (a trial killed before its first checkpoint starts over) and skips every trial whose
evaluation.json records the requested --total_steps and evaluation, so it also works on another machine with DIR
copied over. On --resume the flags not given come from DIR/sweep.json; a larger --total_steps trains every trial on
from its checkpoint, more --seeds or --tasks add trials.

Outputs under --logdir:
  sweep.json          the sweep's flags (what a bare --resume reuses)
  results.csv         a row per evaluated trial (`RESULT_COLUMNS`); rewritten atomically as trials finish; a blank
                      cell is an undefined value (a CoT when no episode moved forward; w_en of a reward without an
                      energy term), never nan
  trials/<name>/      the training run (config.json, metrics.csv, checkpoint.pt, policy.pt, ...), train.log (the
                      child's output) and evaluation.json
  ray_results/        Ray Tune's experiment records (progress.csv, result.json per trial; not needed to resume)

Ray (`pip install -e .[sweep]`) starts locally with one CPU per CPU core of this machine and no dashboard; each
trial reserves --cpus_per_trial CPUs (and uses that many torch threads). With --address, every node needs this
package installed and DIR on a shared file system.

This module is the command: its flags, the checks of their values and `run`. The parts are in laelaps_dmc/sweeps/
(specs: the grid; trial: one trial's process; state, live, results: what the trial directories hold, report and
sum up; driver: Ray Tune); their public names are re-exported here.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any, Dict, List, Optional, Sequence

from absl import flags

from laelaps_dmc.learning import checkpoints
from laelaps_dmc import cli, config as config_lib, suite
# The parts' public names, re-exported: `sweep.<name>` is what tests and benchmarks/campaign_report.py use.
from laelaps_dmc.sweeps.driver import local_cpus, run_tune, tune_api, tune_trainable  # noqa: F401
from laelaps_dmc.sweeps.live import final_metrics, progress  # noqa: F401
from laelaps_dmc.sweeps.results import (RESULT_COLUMNS, cell as _cell, collect_rows, result_row,  # noqa: F401
                                        results_table, write_results)
from laelaps_dmc.sweeps.specs import (check_task_builds, make_specs, train_argv, trial_config, trial_name,  # noqa: F401
                                      uses_w_en)
from laelaps_dmc.sweeps.state import (EVALUATION_FILE, FINAL_POLICIES, LOCK_FILE, RAY_DIR, RESULTS_FILE,  # noqa: F401
                                      SWEEP_FILE, TRAIN_LOG, TRIALS_DIR, is_complete, read_evaluation)
from laelaps_dmc.sweeps.trial import (REPORT_SECONDS, STOP_GRACE_SECONDS, STOP_SIGNAL, STOPPED_EXIT,  # noqa: F401
                                      child_main as _trial_process_main, run_trial, trial_process)

TASKS = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
#: Flags a bare `--resume` takes from sweep.json.
SAVED_FLAGS = ("tasks", "seeds", "algo", "preset", "w_en", "total_steps", "task_kwargs", "run_kwargs",
               "eval_episodes", "eval_seed", "cpus_per_trial", "max_failures", "final_policy")
#: Train flags the sweep sets itself (per trial), so --run_kwargs may not.
OWN_TRAIN_FLAGS = ("task", "seed", "algo", "preset", "total_steps", "task_kwargs", "logdir", "progress")


def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    from laelaps_dmc.learning.learners import LEARNERS
    flags.DEFINE_list("tasks", ["trot_energy"], f"comma-separated task names ({', '.join(TASKS)})", flag_values=fv)
    flags.DEFINE_list("seeds", ["0"], "comma-separated training seeds (integers >= 0)", flag_values=fv)
    flags.DEFINE_enum("algo", None, list(LEARNERS), "learning algorithm of every trial (default: the preset's, else "
                      "train's default sac)", flag_values=fv)
    flags.DEFINE_enum("preset", None, list(getattr(config_lib, "PRESETS", {})), "train's named preset "
                      "(laelaps_dmc.config.PRESETS) for every trial; default: none, the paper's SAC", flag_values=fv)
    flags.DEFINE_list("w_en", [], "comma-separated energy weights w_en [m/J] (>= 0) put into task_kwargs['w_en']; "
                      "one trial per value; default: the task's own w_en", flag_values=fv)
    flags.DEFINE_integer("total_steps", 20_000, "agent steps per trial (0.5 s of simulated time each)",
                         flag_values=fv)
    flags.DEFINE_string("logdir", None, "the sweep's directory (required)", flag_values=fv)
    flags.DEFINE_bool("resume", False, "continue the sweep in --logdir: unfinished trials from their checkpoints, "
                      "finished ones skipped; flags not given come from its sweep.json", flag_values=fv)
    flags.DEFINE_string("address", None, "Ray cluster to join (e.g. auto or HOST:6379); default: start Ray locally",
                        flag_values=fv)
    flags.DEFINE_integer("cpus_per_trial", 1, "CPUs each trial reserves in Ray and torch threads it uses",
                         flag_values=fv)
    flags.DEFINE_integer("max_failures", 1, "times Tune restarts a failed trial (from its checkpoint)",
                         flag_values=fv)
    flags.DEFINE_string("task_kwargs", "{}", "JSON object of task arguments for every trial, e.g. "
                        "'{\"time_limit\": 5.0}'", flag_values=fv)
    flags.DEFINE_string("run_kwargs", "{}", "JSON object of further train flags for every trial, e.g. "
                        "'{\"buffer_size\": 1000, \"eval_every\": 0}' (not: " + ", ".join(OWN_TRAIN_FLAGS) + ")",
                        flag_values=fv)
    flags.DEFINE_integer("eval_episodes", 10, "episodes of each trial's final evaluation", flag_values=fv)
    flags.DEFINE_enum("final_policy", "last", list(FINAL_POLICIES), "the actor each trial's final evaluation "
                      "scores: last (policy.pt) or best (best_policy.pt, the best of train's evaluations by its "
                      "--keep_best, set with --run_kwargs '{\"keep_best\": \"cost_of_transport\"}')",
                      flag_values=fv)
    flags.DEFINE_integer("eval_seed", 100, "seed of the final evaluation's first episode (then +1, ...; away from "
                         "the training seeds)", flag_values=fv)


def _float_list(flag: str, values: Sequence[str]) -> List[float]:
    """A comma-separated list of finite numbers >= 0."""
    text = ",".join(values)
    try:
        out = [float(v) for v in values]
    except ValueError:
        raise cli.FlagError(f"--{flag}={text!r}: expected numbers separated by commas, e.g. 0,3e-4,1e-3") from None
    if not all(math.isfinite(v) and v >= 0 for v in out):
        raise cli.FlagError(f"--{flag}={text!r}: expected finite numbers >= 0")
    return out


def _once(flag: str, values: Sequence) -> None:
    cli.check(len(set(values)) == len(values), flag, ",".join(map(str, values)), "each value once")


def _settings(f, saved: Optional[Dict[str, Any]]) -> Dict[str, Any]:
    """The flag values, with sweep.json's for the flags not given on a resume."""
    return {name: saved[name] if saved is not None and name in saved and not f[name].present else f[name].value
            for name in SAVED_FLAGS}


def check_settings(raw: Dict[str, Any]) -> Dict[str, Any]:
    """Parses and checks the sweep's settings; FlagError names the bad flag value and what is allowed."""
    s = dict(raw)
    s["tasks"] = [t.strip() for t in raw["tasks"]]
    for task in s["tasks"]:
        cli.check(task in TASKS, "tasks", ",".join(s["tasks"]), f"task names from {list(TASKS)}")
    cli.check(bool(s["tasks"]), "tasks", "", f"task names from {list(TASKS)}")
    _once("tasks", s["tasks"])
    s["seeds"] = cli.int_list("seeds", raw["seeds"], minimum=0)
    _once("seeds", s["seeds"])
    s["w_en"] = _float_list("w_en", raw["w_en"])
    _once("w_en", s["w_en"])
    cli.check(s["total_steps"] >= 1, "total_steps", s["total_steps"], "an integer >= 1")
    cli.check(s["eval_episodes"] >= 1, "eval_episodes", s["eval_episodes"], "an integer >= 1")
    cli.check(s["eval_seed"] >= 0, "eval_seed", s["eval_seed"], "an integer >= 0")
    cli.check(s["cpus_per_trial"] >= 1, "cpus_per_trial", s["cpus_per_trial"], "an integer >= 1")
    cli.check(s["max_failures"] >= 0, "max_failures", s["max_failures"], "an integer >= 0")
    s["task_kwargs"] = cli.json_dict("task_kwargs", raw["task_kwargs"])
    s["run_kwargs"] = cli.json_dict("run_kwargs", raw["run_kwargs"])
    cli.check(s["final_policy"] in FINAL_POLICIES, "final_policy", s["final_policy"], f"one of {list(FINAL_POLICIES)}")
    cli.check(not (s["final_policy"] == "best" and s["run_kwargs"].get("keep_best") == "none"), "final_policy",
              s["final_policy"], "last when --run_kwargs sets keep_best none (no best_policy.pt is written)")
    if s["w_en"]:
        cli.check("w_en" not in s["task_kwargs"], "task_kwargs", raw["task_kwargs"], "no w_en beside --w_en")
        for task in s["tasks"]:
            if not uses_w_en(task):
                raise cli.FlagError(f"--w_en={','.join(raw['w_en'])!r}: task {task!r} (reward "
                                    f"{suite.task_config(task).reward!r}) has no energy term for w_en to weight; "
                                    "sweep w_en over energy tasks only")
    allowed = sorted(set(config_lib.RUN_FIELDS + config_lib.LEARNER_FIELDS) - set(OWN_TRAIN_FLAGS))
    for key in s["run_kwargs"]:
        if key not in allowed:
            raise cli.FlagError(f"--run_kwargs key {key!r} is not a train flag the sweep passes on; allowed: "
                                f"{allowed} (the sweep sets {', '.join(OWN_TRAIN_FLAGS)} itself)")
    return s


def _check_logdir(logdir: str, resume: bool, specs: Sequence[Dict[str, Any]]) -> None:
    """Without --resume the sweep's directory must be new to it; with --resume every trial directory that holds a
    run must hold this trial's run (train's own check of the identity fields, before Ray starts)."""
    from laelaps_dmc import train
    if not resume:
        existing = [s["name"] for s in specs if os.path.exists(s["logdir"])]
        if os.path.exists(os.path.join(logdir, SWEEP_FILE)) or existing:
            which = f" (trials {existing[:3]})" if existing else ""
            raise cli.FlagError(f"--logdir {logdir} already holds a sweep{which}; pass --resume to continue it or "
                                "choose another --logdir")
        return
    for spec in specs:
        if os.path.exists(os.path.join(spec["logdir"], train.CHECKPOINT_FILE)) and not is_complete(spec):
            cfg, explicit = trial_config(spec["train_argv"])
            train.resolve_logdir(cfg, True, explicit)


def run(f) -> int:
    """The tool on parsed flag values `f`."""
    cli.check(bool(f.logdir), "logdir", f.logdir, "the sweep's directory")
    logdir = os.path.abspath(f.logdir)
    saved_path = os.path.join(logdir, SWEEP_FILE)
    if f.resume and not os.path.exists(saved_path) and not os.path.isdir(os.path.join(logdir, TRIALS_DIR)):
        raise cli.FlagError(f"--resume: {logdir} holds no sweep ({SWEEP_FILE} and {TRIALS_DIR}/ are missing); drop "
                            "--resume to start one")
    saved = checkpoints.read_json(saved_path) if f.resume and os.path.exists(saved_path) else None
    raw = _settings(f, saved)
    s = check_settings(raw)
    if not f.address:
        cli.check(s["cpus_per_trial"] <= local_cpus(), "cpus_per_trial", s["cpus_per_trial"],
                  f"at most the {local_cpus()} CPU cores of this machine")
    specs = make_specs(s, logdir)
    _check_logdir(logdir, f.resume, specs)
    check_task_builds(specs)
    os.makedirs(os.path.join(logdir, TRIALS_DIR), exist_ok=True)
    checkpoints.write_json(saved_path, {k: raw[k] for k in SAVED_FLAGS})
    todo = [spec for spec in specs if not is_complete(spec)]
    write_results(logdir)
    print(f"sweep {logdir}: {len(specs)} trials, {len(specs) - len(todo)} already evaluated, {len(todo)} to run",
          flush=True)
    errors = run_tune(todo, logdir, s["cpus_per_trial"], s["max_failures"], f.address) if todo else []
    rows = write_results(logdir)
    if rows:
        print(results_table(rows))
    print(f"wrote {os.path.join(logdir, RESULTS_FILE)}: {len(rows)} rows", flush=True)
    for name, error in errors:
        first = str(error).strip().splitlines()
        print(f"trial {name} failed: {first[0] if first else type(error).__name__}; see "
              f"{os.path.join(logdir, TRIALS_DIR, name, TRAIN_LOG)}", file=sys.stderr)
    unfinished = [spec["name"] for spec in todo if not is_complete(spec)]
    if unfinished:  # failed, or stopped (Ctrl-C): their checkpoints stay
        print(f"{len(unfinished)} of {len(specs)} trials unfinished; continue with python -m laelaps_dmc.sweep "
              f"--logdir {f.logdir} --resume", file=sys.stderr)
    return 1 if unfinished else 0


if __name__ == "__main__":
    cli.run_tool(define_flags, run)
