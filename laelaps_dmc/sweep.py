r"""Training campaigns on Ray Tune: one training run per (task, seed, w_en), each with its final evaluation, and a
results table: `python -m laelaps_dmc.sweep`.

    python -m laelaps_dmc.sweep --tasks trot,trot_energy --seeds 0,1 --total_steps 20000 --logdir sweeps/paper
    python -m laelaps_dmc.sweep --tasks trot_energy --w_en 0,3e-4,1e-3 --seeds 0,1 --logdir sweeps/w_en
    python -m laelaps_dmc.sweep --logdir sweeps/paper --resume            # continue a killed sweep
    python -m laelaps_dmc.sweep ... --address auto                        # on a running Ray cluster

Each trial is `laelaps_dmc.train.train` with the `RunConfig` that `python -m laelaps_dmc.train --task T --seed S
--algo A --preset P --task_kwargs ... --total_steps N --logdir DIR/trials/<task>_<algo>_seed<S>_wen<w>` would build
(--w_en values go into task_kwargs["w_en"]; without --w_en the task's own w_en applies and names the trial), run in a
child process of the Tune trial (train's stop signals need a main thread; when the trial's Ray worker stops or dies
the child gets one SIGTERM, so train writes its checkpoint first). When training ends, the child evaluates the
run's policy.pt (with --final_policy best: its best_policy.pt, the best of train's own evaluations) with
`laelaps_dmc.evaluate.evaluate` over `--eval_episodes` (10) seeded episodes from `--eval_seed` (100, away from the
training seeds) and writes `evaluation.json` (strict JSON) into the trial directory.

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
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence

from absl import flags

from laelaps_dmc.learning import checkpoints
from laelaps_dmc import cli, config as config_lib, suite
from laelaps_dmc.env import rewards

TASKS = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
SWEEP_FILE, RESULTS_FILE, TRIALS_DIR, RAY_DIR = "sweep.json", "results.csv", "trials", "ray_results"
EVALUATION_FILE, TRAIN_LOG, LOCK_FILE = "evaluation.json", "train.log", ".sweep.lock"
#: Flags a bare `--resume` takes from sweep.json.
SAVED_FLAGS = ("tasks", "seeds", "algo", "preset", "w_en", "total_steps", "task_kwargs", "run_kwargs",
               "eval_episodes", "eval_seed", "cpus_per_trial", "max_failures", "final_policy")
#: --final_policy: the actor file the final evaluation scores.
FINAL_POLICIES = {"last": "policy.pt", "best": "best_policy.pt"}
#: Train flags the sweep sets itself (per trial), so --run_kwargs may not.
OWN_TRAIN_FLAGS = ("task", "seed", "algo", "preset", "total_steps", "task_kwargs", "logdir", "progress")
#: results.csv, one row per evaluated trial. total_steps: the budget; steps: the steps trained; train_seconds: the
#: training wall-clock over all resumes without train's own evaluations [s]; the metric columns are means over the
#: final evaluation's episodes (success / fallen: rates; policy: the actor file they score), the CoT with its 95 %
#: bootstrap interval and the number of episodes it covers (an episode that did not move forward has no CoT).
RESULT_COLUMNS = ("trial", "task", "algo", "preset", "seed", "w_en", "total_steps", "steps", "train_seconds",
                  "policy", "eval_episodes", "eval_seeds", "cost_of_transport", "cost_of_transport_low",
                  "cost_of_transport_high", "cost_of_transport_episodes", "success", "speed", "max_abs_yaw",
                  "distance", "fallen")
#: Seconds between a trial's progress reports to Tune (a read of the tail of its metrics.csv).
REPORT_SECONDS = 10.0
#: Seconds a stopped trial's child gets to write its checkpoint after SIGTERM before it is killed, and that a new
#: child waits for an old one to release the trial directory.
STOP_GRACE_SECONDS = 120.0
#: Exit status of the trial child when train stopped on a signal (checkpoint written, not finished).
STOPPED_EXIT = 3


# ====================================================================================================================
# The grid: trial specifications
# ====================================================================================================================

def uses_w_en(task: str) -> bool:
    """Whether the task's reward has the energy term that w_en weights (probed on one step record)."""
    reward = rewards.get(suite.task_config(task).reward)
    step = rewards.StepRecord(e_act=1.0, e_el=1.0, dx=0.1, dx_ep=1.0)
    return reward(step, rewards.RewardWeights(w_en=0.0))[0] != reward(step, rewards.RewardWeights(w_en=1.0))[0]


def trial_name(task: str, algo: str, seed: int, w_en: float) -> str:
    """`trot_energy_sac_seed0_wen0.0003`: the trial's directory under DIR/trials."""
    return f"{task}_{algo}_seed{seed}_wen{format(w_en, 'g')}"


def _flag_value(value) -> str:
    """A plain value as a train command-line value: lists comma-separated, dicts as JSON, bools true/false."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return ",".join(str(v) for v in value)
    if isinstance(value, dict):
        return json.dumps(value)
    return str(value)


def train_argv(task: str, seed: int, total_steps: int, logdir: str, task_kwargs: Dict[str, Any],
               algo: Optional[str], preset: Optional[str], run_kwargs: Dict[str, Any], threads: int) -> List[str]:
    """The `python -m laelaps_dmc.train` flags of one trial (without the program name)."""
    argv = [f"--task={task}", f"--seed={seed}", f"--total_steps={total_steps}", f"--logdir={logdir}",
            f"--task_kwargs={json.dumps(task_kwargs, sort_keys=True)}", "--progress=false"]
    argv += [f"--algo={algo}"] if algo else []
    argv += [f"--preset={preset}"] if preset else []
    run_kwargs = {"torch_threads": threads, **run_kwargs}
    return argv + [f"--{k}={_flag_value(v)}" for k, v in sorted(run_kwargs.items())]


def trial_config(argv: Sequence[str]):
    """(RunConfig, explicitly given field names) exactly as `python -m laelaps_dmc.train` builds them from `argv`:
    presets and the algorithm's own defaults included."""
    from laelaps_dmc import train
    fv = flags.FlagValues()
    train.define_flags(fv)
    try:
        fv(["train", *argv])
    except flags.Error as e:
        raise cli.FlagError(f"a trial's train flags are refused ({e}); check --run_kwargs, --algo and --preset") \
            from None
    return train.config_from_flags(fv)


def make_specs(s: Dict[str, Any], logdir: str) -> List[Dict[str, Any]]:
    """One spec per (task, w_en, seed), in that order: name, train flags, evaluation settings, labels.

    `s` holds the checked settings (`check_settings`). Every trial's configuration is built here, so a bad value
    fails before Ray starts.
    """
    specs, names = [], set()
    for task in s["tasks"]:
        for w_en in s["w_en"] or [None]:
            task_kwargs = dict(s["task_kwargs"], **({} if w_en is None else {"w_en": w_en}))
            try:  # the whole task (arena and robot arguments too), as train builds it
                w_eff = suite.build_task(task, **task_kwargs).config.weights.w_en
            except (TypeError, ValueError) as e:
                raise cli.FlagError(f"--task_kwargs={json.dumps(task_kwargs)} for task {task!r}: {e}") from None
            for seed in s["seeds"]:
                probe = train_argv(task, seed, s["total_steps"], "unused", task_kwargs, s["algo"], s["preset"],
                                   s["run_kwargs"], s["cpus_per_trial"])
                cfg, _ = trial_config(probe)
                name = trial_name(task, cfg.learner.algo, seed, w_eff)
                if name in names:
                    raise cli.FlagError(f"two trials would share the directory {name!r}; give each --tasks, --seeds "
                                        "and --w_en value once")
                names.add(name)
                trial_logdir = os.path.join(logdir, TRIALS_DIR, name)
                specs.append({
                    "name": name, "logdir": trial_logdir, "task": task, "algo": cfg.learner.algo,
                    "preset": cfg.preset, "seed": seed, "w_en": w_eff if uses_w_en(task) else None,
                    "total_steps": s["total_steps"], "eval_episodes": s["eval_episodes"], "eval_seed": s["eval_seed"],
                    "final_policy": s["final_policy"],
                    "train_argv": train_argv(task, seed, s["total_steps"], trial_logdir, task_kwargs, s["algo"],
                                             s["preset"], s["run_kwargs"], s["cpus_per_trial"]),
                    "cwd": os.getcwd()})
    return specs


def _check_task_builds(specs: Sequence[Dict[str, Any]]) -> None:
    """Builds each distinct task once (bad arena / robot task_kwargs and action priors fail here, not in Ray)."""
    from laelaps_dmc import train
    seen = set()
    for spec in specs:
        cfg, _ = trial_config(spec["train_argv"])
        key = (cfg.task, json.dumps(cfg.task_kwargs, sort_keys=True), cfg.learner.action_prior)
        if key not in seen:
            seen.add(key)
            train.env_arguments(cfg)


# ====================================================================================================================
# A trial's state on disk
# ====================================================================================================================

def read_evaluation(logdir: str) -> Optional[Dict[str, Any]]:
    """The trial's evaluation.json, or None when there is none or it cannot be read."""
    path = os.path.join(logdir, EVALUATION_FILE)
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError):
        return None


def is_complete(spec: Dict[str, Any]) -> bool:
    """The trial trained for the requested total_steps and recorded the requested final evaluation."""
    data = read_evaluation(spec["logdir"])
    if not data or "evaluation" not in data:
        return False
    seeds = data["evaluation"].get("seeds", [])
    return (data.get("total_steps") == spec["total_steps"] and len(seeds) == spec["eval_episodes"]
            and bool(seeds) and seeds[0] == spec["eval_seed"]
            and data.get("final_policy", "last") == spec.get("final_policy", "last"))


def _clear_unresumable(logdir: str) -> None:
    """A run killed before its first checkpoint: its files would block a fresh start and hold nothing to resume."""
    for entry in os.listdir(logdir):
        if entry in (TRAIN_LOG, LOCK_FILE):
            continue
        path = os.path.join(logdir, entry)
        if os.path.isdir(path):
            shutil.rmtree(path)
        else:
            os.remove(path)


def _complete_rows(text: str) -> List[Dict[str, str]]:
    """Rows of a CSV text whose last line may be cut short (the writer is running): complete rows only."""
    text = text[: text.rfind("\n") + 1]
    return [r for r in csv.DictReader(io.StringIO(text)) if None not in r.values()]


def progress(spec: Dict[str, Any], tail_bytes: int = 65536) -> Dict[str, Any]:
    """The trial's progress for the live table, from the tail of its metrics.csv: step, episodes, the last training
    episode's return / distance [m] / CoT and the last evaluation's distance [m]."""
    path = os.path.join(spec["logdir"], "metrics.csv")
    out: Dict[str, Any] = {"phase": "train", "step": 0}
    try:
        with open(path, "rb") as f:
            header = f.readline()
            start = max(len(header), os.fstat(f.fileno()).st_size - tail_bytes)
            f.seek(start)
            tail = f.read()
    except OSError:
        return out
    if start > len(header):
        tail = tail[tail.find(b"\n") + 1:]  # the tail starts inside a row
    rows = _complete_rows((header + tail).decode(errors="replace"))
    for row in rows:
        if row.get("step"):
            out["step"] = int(float(row["step"]))
        if row.get("episodes"):
            out["episodes"] = int(float(row["episodes"]))
        if row.get("kind") == "episode":  # the last episode's values; an undefined CoT is left out
            for key, label in (("return", "ep_return"), ("distance", "ep_distance"), ("cost_of_transport", "ep_cot")):
                out.pop(label, None)
                if row.get(key):
                    out[label] = float(row[key])
        if row.get("kind") == "eval" and row.get("distance"):
            out["eval_distance"] = float(row["distance"])
        if row.get("train_seconds"):
            out["train_seconds"] = float(row["train_seconds"])
    if out["step"] >= spec["total_steps"]:
        out["phase"] = "evaluate"
    return _rounded(out)


def final_metrics(spec: Dict[str, Any]) -> Dict[str, Any]:
    """The live table's last row of a finished trial: the final evaluation's means (undefined values left out)."""
    data = read_evaluation(spec["logdir"]) or {}
    row = result_row(data) if data else {}
    out = {"phase": "done", "step": data.get("steps"), "train_seconds": data.get("train_seconds"),
           "cot": row.get("cost_of_transport"), "cot_low": row.get("cost_of_transport_low"),
           "cot_high": row.get("cost_of_transport_high"), "success": row.get("success"), "speed": row.get("speed")}
    return _rounded({k: v for k, v in out.items() if v is not None})


def _rounded(metrics: Dict[str, Any]) -> Dict[str, Any]:
    """Readable table cells: seconds to 1 s, the rest to 4 significant digits."""
    return {k: (round(v) if k == "train_seconds" else float(f"{v:.4g}")) if isinstance(v, float) else v
            for k, v in metrics.items()}


# ====================================================================================================================
# One trial: the training child process and its final evaluation
# ====================================================================================================================

#: The signal that asks a trial's child to stop: its parent sends it, and the kernel when the parent dies.
STOP_SIGNAL = signal.SIGUSR1


def _die_with_parent(parent_pid: int) -> None:
    """Stops like train on SIGTERM (checkpoint, exit) when the Tune worker that started us dies (Linux) or asks.

    Both requests may come (the worker's stop, then its exit): STOP_SIGNAL turns the first into one SIGTERM, as a
    second SIGTERM would make train stop at once without its checkpoint.
    """
    requested = []

    def on_stop(signum, frame):
        if not requested:
            requested.append(signum)
            os.kill(os.getpid(), signal.SIGTERM)

    signal.signal(STOP_SIGNAL, on_stop)
    if sys.platform.startswith("linux"):
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, STOP_SIGNAL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:  # died before the prctl
        sys.exit(STOPPED_EXIT)


def _lock_trial(logdir: str):
    """An exclusive lock on the trial directory for this process's lifetime (released by the kernel, even on
    SIGKILL): a child stopped by a sweep's end may still be writing its checkpoint when a resumed sweep starts."""
    import fcntl
    lock = open(os.path.join(logdir, LOCK_FILE), "a+")
    deadline = time.monotonic() + STOP_GRACE_SECONDS
    while True:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            if time.monotonic() > deadline:
                lock.seek(0)
                raise RuntimeError(f"{logdir} is in use by another training process (pid {lock.read().strip()}); is "
                                   "another sweep running on this directory?") from None
            time.sleep(1.0)
    lock.seek(0)
    lock.truncate()
    lock.write(str(os.getpid()))
    lock.flush()
    return lock


def trial_process(spec: Dict[str, Any]) -> int:
    """The child: train (resumed from checkpoint.pt when there is one), then the final evaluation. Exit status."""
    from laelaps_dmc import evaluate as evaluate_lib, train
    cfg, explicit = trial_config(spec["train_argv"])
    lock = _lock_trial(cfg.logdir)  # noqa: F841 (held until exit)
    resume = os.path.exists(os.path.join(cfg.logdir, train.CHECKPOINT_FILE))
    if not resume and os.path.isdir(cfg.logdir):
        _clear_unresumable(cfg.logdir)
    result = train.train(cfg, resume=resume, explicit=explicit)
    if result.get("stopped"):
        return STOPPED_EXIT
    t0 = time.time()
    final_policy = spec.get("final_policy", "last")
    policy_file = FINAL_POLICIES[final_policy]
    if not os.path.isfile(os.path.join(cfg.logdir, policy_file)):
        # No evaluation qualified for best_policy.pt (e.g. none reached every goal): the last actor, and it says so.
        print(f"{spec['name']}: no {policy_file} (no evaluation qualified under --keep_best "
              f"{cfg.keep_best}); the final evaluation scores {train.POLICY_FILE}", flush=True)
        policy_file = train.POLICY_FILE
    report = evaluate_lib.evaluate(cfg.task, os.path.join(cfg.logdir, policy_file), spec["eval_episodes"],
                                   spec["eval_seed"], task_kwargs=cfg.task_kwargs, label=spec["name"])
    checkpoints.write_json(os.path.join(cfg.logdir, EVALUATION_FILE), {
        "trial": spec["name"], "task": cfg.task, "algo": cfg.learner.algo, "preset": cfg.preset, "seed": cfg.seed,
        "w_en": spec["w_en"], "total_steps": spec["total_steps"], "steps": int(result["step"]),
        "train_seconds": float(result.get("train_seconds", 0.0)), "updates": int(result["updates"]),
        "evaluation_seconds": time.time() - t0, "policy": policy_file, "final_policy": final_policy,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "evaluation": report})
    print(f"{spec['name']}: final evaluation over {spec['eval_episodes']} episodes written to {EVALUATION_FILE}",
          flush=True)
    return 0


def _trial_process_main() -> None:
    """Entry point of the child: `python -c ... SPEC_JSON PARENT_PID`."""
    spec, parent_pid = json.loads(sys.argv[1]), int(sys.argv[2])
    _die_with_parent(parent_pid)
    sys.exit(trial_process(spec))


_CHILD_CODE = "from laelaps_dmc import sweep; sweep._trial_process_main()"


def _stop(proc: subprocess.Popen) -> None:
    """STOP_SIGNAL (train checkpoints and exits), then SIGKILL after the grace period."""
    proc.send_signal(STOP_SIGNAL)
    try:
        proc.wait(timeout=STOP_GRACE_SECONDS)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _log_tail(path: str, lines: int = 15) -> str:
    try:
        with open(path, errors="replace") as f:
            return "".join(f.readlines()[-lines:])
    except OSError:
        return ""


def run_trial(spec: Dict[str, Any], report: Callable[[Dict[str, Any]], None]) -> Dict[str, Any]:
    """Runs one trial to its final evaluation in a child process, calling `report` with its progress every
    REPORT_SECONDS and with the final metrics. Raises RuntimeError when the child fails."""
    if not is_complete(spec):
        os.makedirs(spec["logdir"], exist_ok=True)
        log_path = os.path.join(spec["logdir"], TRAIN_LOG)
        package_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (package_root, os.environ.get("PYTHONPATH"))
                                                             if p))
        cwd = spec["cwd"] if os.path.isdir(spec["cwd"]) else spec["logdir"]  # relative prior paths resolve there
        with open(log_path, "a") as log:
            log.write(f"--- {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())} trial {spec['name']}\n")
            log.flush()
            # Its own session: Ray's clean-up of a stopped worker's process group would kill it before it
            # checkpoints; the kernel signals it instead when this worker exits (`_die_with_parent`).
            proc = subprocess.Popen([sys.executable, "-c", _CHILD_CODE, json.dumps(spec), str(os.getpid())],
                                    stdout=log, stderr=subprocess.STDOUT, cwd=cwd, env=env, start_new_session=True)
            try:
                while True:
                    try:
                        status = proc.wait(timeout=REPORT_SECONDS)
                        break
                    except subprocess.TimeoutExpired:
                        report(progress(spec))
            finally:
                if proc.poll() is None:  # the trial is being stopped: let train write its checkpoint
                    _stop(proc)
        if status != 0:
            what = "was stopped by a signal (checkpoint written)" if status == STOPPED_EXIT else \
                f"failed with exit status {status}"
            raise RuntimeError(f"trial {spec['name']} {what}; last lines of {log_path}:\n{_log_tail(log_path)}")
    metrics = final_metrics(spec)
    report(metrics)
    return metrics


def tune_api():
    """(report, RunConfig, FailureConfig) of the installed Ray: Tune's own since Ray 2.41, Ray Train's before (in
    Ray 2.9-2.40 `tune.report` only raises a DeprecationWarning)."""
    from ray import tune
    if hasattr(tune, "RunConfig"):
        return tune.report, tune.RunConfig, tune.FailureConfig
    from ray import train
    return train.report, train.RunConfig, train.FailureConfig


def tune_trainable(config: Dict[str, Any], specs: Dict[str, Dict[str, Any]]) -> None:
    """The Ray Tune function trainable: the trial named config["trial"], its progress reported to Tune."""
    report, _, _ = tune_api()
    run_trial(specs[config["trial"]], report)


# ====================================================================================================================
# results.csv
# ====================================================================================================================

def result_row(data: Dict[str, Any]) -> Dict[str, Any]:
    """A results.csv row (`RESULT_COLUMNS`) from a trial's evaluation.json; None for an undefined value."""
    ev = data["evaluation"]
    summary, ci, seeds = ev["summary"], ev["ci95"], ev["seeds"]
    row = {k: data.get(k) for k in ("trial", "task", "algo", "preset", "seed", "w_en", "total_steps", "steps",
                                    "train_seconds")}
    row["policy"] = data.get("policy", FINAL_POLICIES["last"])
    row["preset"] = row["preset"] or None
    row.update({"eval_episodes": len(ev["episodes"]), "eval_seeds": f"{seeds[0]}-{seeds[-1]}",
                "cost_of_transport": summary["cost_of_transport"]["mean"],
                "cost_of_transport_low": ci["cost_of_transport"]["low"],
                "cost_of_transport_high": ci["cost_of_transport"]["high"],
                "cost_of_transport_episodes": summary["cost_of_transport"]["episodes"]})
    for key in ("success", "speed", "max_abs_yaw", "distance", "fallen"):
        row[key] = summary[key]["mean"]
    return row


def _cell(value) -> str:
    """A CSV cell: blank for an undefined (None or non-finite) value, floats to 6 significant digits."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def collect_rows(logdir: str) -> List[Dict[str, Any]]:
    """The rows of every trial directory under DIR/trials with an evaluation.json, by task, algo, w_en, seed."""
    trials = os.path.join(logdir, TRIALS_DIR)
    rows = []
    for name in sorted(os.listdir(trials)) if os.path.isdir(trials) else []:
        data = read_evaluation(os.path.join(trials, name))
        if data and "evaluation" in data:
            rows.append(result_row(data))
    key = lambda r: (str(r["task"]), str(r["algo"]), -1.0 if r["w_en"] is None else r["w_en"], r["seed"], r["trial"])
    return sorted(rows, key=key)


def write_results(logdir: str) -> List[Dict[str, Any]]:
    """Rewrites DIR/results.csv atomically from the trial directories; returns its rows."""
    rows = collect_rows(logdir)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(RESULT_COLUMNS)
    writer.writerows([[_cell(row[c]) for c in RESULT_COLUMNS] for row in rows])
    checkpoints.atomic_write_bytes(os.path.join(logdir, RESULTS_FILE), lambda f: f.write(buffer.getvalue().encode()))
    return rows


def results_table(rows: Sequence[Dict[str, Any]]) -> str:
    """The results as a fixed-width text table: CoT [95 % interval] (episodes), success rate, speed [m/s]."""
    def interval(r):
        if r["cost_of_transport"] is None:
            return "n/a"
        return (f"{r['cost_of_transport']:.2f} [{r['cost_of_transport_low']:.2f}, "
                f"{r['cost_of_transport_high']:.2f}] ({r['cost_of_transport_episodes']}/{r['eval_episodes']})")
    width = max([len("trial")] + [len(r["trial"]) for r in rows])
    lines = [f"{'trial':<{width}}  {'steps':>6}  {'train s':>8}  {'CoT [95 % CI] (episodes)':<30}  success  speed"]
    for r in rows:
        lines.append(f"{r['trial']:<{width}}  {r['steps']:>6}  {r['train_seconds']:>8.0f}  {interval(r):<30}  "
                     f"{100 * r['success']:>6.0f}%  {r['speed']:.3f}")
    return "\n".join(lines)


# ====================================================================================================================
# Ray Tune
# ====================================================================================================================

def local_cpus() -> int:
    """CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _results_callback(logdir: str):
    from ray import tune

    class ResultsCallback(tune.Callback):
        """Rewrites results.csv whenever a trial finishes (its evaluation.json is then on disk)."""

        def on_trial_complete(self, iteration, trials, trial, **info):
            write_results(logdir)

    return ResultsCallback()


def run_tune(specs: Sequence[Dict[str, Any]], logdir: str, cpus_per_trial: int, max_failures: int,
             address: Optional[str]) -> List[tuple]:
    """Runs the trials on Ray Tune with a live CLIReporter table; returns (trial name, error) of the failed ones."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # Tune's newer console output ignores the CLIReporter
    # A stopping Ray worker SIGKILLs its direct children; ours get a signal (PR_SET_PDEATHSIG) and checkpoint first.
    # Only for the local Ray this starts: a cluster's workers have the settings they were started with.
    os.environ.setdefault("RAY_kill_child_processes_on_worker_exit", "0")
    import logging
    import ray
    from ray import tune
    if address:
        ray.init(address=address, logging_level=logging.WARNING)
    else:
        ray.init(num_cpus=local_cpus(), include_dashboard=False, logging_level=logging.WARNING,
                 object_store_memory=100 * 1024 ** 2)  # the trials exchange no data through the object store
    try:
        # The trainable from the importable module, not __main__, so Ray's workers import it rather than unpickle it.
        module = importlib.import_module("laelaps_dmc.sweep")
        _, run_config, failure_config = tune_api()
        by_name = {s["name"]: s for s in specs}
        trainable = tune.with_resources(tune.with_parameters(module.tune_trainable, specs=by_name),
                                        {"cpu": cpus_per_trial})
        reporter = tune.CLIReporter(
            metric_columns={"phase": "phase", "step": "step", "episodes": "episodes", "ep_return": "return",
                            "ep_distance": "dist m", "ep_cot": "CoT", "train_seconds": "train s", "cot": "final CoT",
                            "success": "success"},
            parameter_columns=[], max_progress_rows=max(20, len(specs)), max_column_length=48,
            max_report_frequency=30)
        tuner = tune.Tuner(
            trainable, param_space={"trial": tune.grid_search(list(by_name))},
            tune_config=tune.TuneConfig(trial_name_creator=lambda t: t.config["trial"],
                                        trial_dirname_creator=lambda t: t.config["trial"]),
            run_config=run_config(
                name=time.strftime("sweep_%Y%m%dT%H%M%SZ", time.gmtime()),
                storage_path=os.path.abspath(os.path.join(logdir, RAY_DIR)), progress_reporter=reporter,
                verbose=1, failure_config=failure_config(max_failures=max_failures),
                callbacks=[_results_callback(logdir)]))
        grid = tuner.fit()
        return [(r.config["trial"], r.error) for r in grid if r.error is not None]
    finally:
        ray.shutdown()


# ====================================================================================================================
# CLI
# ====================================================================================================================

def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    from laelaps_dmc.learning.learners import LEARNERS
    flags.DEFINE_list("tasks", ["trot_energy"], f"comma-separated task names ({', '.join(TASKS)})", flag_values=fv)
    flags.DEFINE_list("seeds", ["0"], "comma-separated training seeds (integers >= 0)", flag_values=fv)
    flags.DEFINE_enum("algo", None, list(LEARNERS), "learning algorithm of every trial (default: the preset's, else "
                      "train's default sac)", flag_values=fv)
    flags.DEFINE_enum("preset", None, list(getattr(config_lib, "PRESETS", {})), "train's named preset "
                      "(laelaps_dmc.config.PRESETS) for every trial", flag_values=fv)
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
    _check_task_builds(specs)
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
