"""One trial: the training child process, its lock on the trial directory and its final evaluation.

A trial runs in a child process of the Tune trial (train's stop signals need a main thread, and Tune runs a function
trainable in a thread; the child's output goes to the trial's train.log). When the trial's Ray worker stops or dies
the child gets one SIGTERM, so train writes its checkpoint first. When training ends, the child evaluates the run's
policy.pt (with --final_policy best: its best_policy.pt, the best of train's own evaluations) with
`laelaps_dmc.evaluate.evaluate` over `--eval_episodes` (10) seeded episodes from `--eval_seed` (100, away from the
training seeds) and writes `evaluation.json` (strict JSON) into the trial directory.

The child is started as `python -c _CHILD_CODE SPEC_JSON PARENT_PID`: `child_main` here is its entry point.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from typing import Any, Callable, Dict

from laelaps_dmc.learning import checkpoints
from laelaps_dmc.sweeps import live, specs as specs_lib, state

#: Seconds between a trial's progress reports to Tune (a read of the tail of its metrics.csv).
REPORT_SECONDS = 10.0
#: Seconds a stopped trial's child gets to write its checkpoint after SIGTERM before it is killed, and that a new
#: child waits for an old one to release the trial directory.
STOP_GRACE_SECONDS = 120.0
#: Exit status of the trial child when train stopped on a signal (checkpoint written, not finished).
STOPPED_EXIT = 3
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
    lock = open(os.path.join(logdir, state.LOCK_FILE), "a+")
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
    cfg, explicit = specs_lib.trial_config(spec["train_argv"])
    lock = _lock_trial(cfg.logdir)  # noqa: F841 (held until exit)
    resume = os.path.exists(os.path.join(cfg.logdir, train.CHECKPOINT_FILE))
    if not resume and os.path.isdir(cfg.logdir):
        state.clear_unresumable(cfg.logdir)
    result = train.train(cfg, resume=resume, explicit=explicit)
    if result.get("stopped"):
        return STOPPED_EXIT
    t0 = time.time()
    final_policy = spec.get("final_policy", "last")
    policy_file = state.FINAL_POLICIES[final_policy]
    if not os.path.isfile(os.path.join(cfg.logdir, policy_file)):
        # No evaluation qualified for best_policy.pt (e.g. none reached every goal): the last actor, and it says so.
        print(f"{spec['name']}: no {policy_file} (no evaluation qualified under --keep_best "
              f"{cfg.keep_best}); the final evaluation scores {train.POLICY_FILE}", flush=True)
        policy_file = train.POLICY_FILE
    report = evaluate_lib.evaluate(cfg.task, os.path.join(cfg.logdir, policy_file), spec["eval_episodes"],
                                   spec["eval_seed"], task_kwargs=cfg.task_kwargs, label=spec["name"])
    checkpoints.write_json(os.path.join(cfg.logdir, state.EVALUATION_FILE), {
        "trial": spec["name"], "task": cfg.task, "algo": cfg.learner.algo, "preset": cfg.preset, "seed": cfg.seed,
        "w_en": spec["w_en"], "total_steps": spec["total_steps"], "steps": int(result["step"]),
        "train_seconds": float(result.get("train_seconds", 0.0)), "updates": int(result["updates"]),
        "evaluation_seconds": time.time() - t0, "policy": policy_file, "final_policy": final_policy,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "evaluation": report,
        "train_physics_timestep": float(cfg.train_physics_timestep), "transfer_gap": _transfer_gap(cfg.logdir)})
    print(f"{spec['name']}: final evaluation over {spec['eval_episodes']} episodes written to "
          f"{state.EVALUATION_FILE}", flush=True)
    return 0


def _transfer_gap(logdir: str):
    """train's transfer_gap.json of a run trained at a coarser physics step; None for a run at the task's step."""
    from laelaps_dmc.training.run import TRANSFER_GAP_FILE
    path = os.path.join(logdir, TRANSFER_GAP_FILE)
    if not os.path.isfile(path):
        return None
    with open(path) as f:
        return json.load(f)


def child_main() -> None:
    """Entry point of the child: `python -c ... SPEC_JSON PARENT_PID`."""
    spec, parent_pid = json.loads(sys.argv[1]), int(sys.argv[2])
    _die_with_parent(parent_pid)
    sys.exit(trial_process(spec))


_CHILD_CODE = "from laelaps_dmc.sweeps import trial; trial.child_main()"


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
    if not state.is_complete(spec):
        os.makedirs(spec["logdir"], exist_ok=True)
        log_path = os.path.join(spec["logdir"], state.TRAIN_LOG)
        # The directory that holds the laelaps_dmc package (this file is laelaps_dmc/sweeps/trial.py).
        package_root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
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
                        report(live.progress(spec))
            finally:
                if proc.poll() is None:  # the trial is being stopped: let train write its checkpoint
                    _stop(proc)
        if status != 0:
            what = "was stopped by a signal (checkpoint written)" if status == STOPPED_EXIT else \
                f"failed with exit status {status}"
            raise RuntimeError(f"trial {spec['name']} {what}; last lines of {log_path}:\n{_log_tail(log_path)}")
    metrics = live.final_metrics(spec)
    report(metrics)
    return metrics
