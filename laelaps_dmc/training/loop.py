"""`train`: a (fresh or resumed) run from its RunConfig to the end, and the loop inside it that collects, stores,
learns, evaluates and checkpoints until --total_steps, --max_train_seconds or a stop signal.

SIGINT / SIGTERM finish the current batch and write a checkpoint (a second one stops at once); --resume continues.
"""

from __future__ import annotations

import os
import random
import signal
import time
from typing import Any, Dict, Sequence

import numpy as np
import torch

from laelaps_dmc import cli
from laelaps_dmc.config import RunConfig
from laelaps_dmc.learning import checkpoints
from laelaps_dmc.training.build import build_run, cat_active, env_arguments, make_collector
from laelaps_dmc.training.logdir import BEST_POLICY_FILE, CHECKPOINT_FILE, REPLAY_DIR, resolve_logdir
from laelaps_dmc.training.run import Run, write_transfer_gap


def _check_device(device: str):
    try:
        torch.device(device)
    except RuntimeError as e:
        raise cli.FlagError(f"--device={device!r} is not a torch device ({e})") from None
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise cli.FlagError(f"--device={device!r} but CUDA is not available; use --device=cpu")


def _quiet_libraries():
    """TorchRL logs an INFO line (with terminal colour codes, even into files) for each storage it creates."""
    import logging
    logging.getLogger("torchrl").setLevel(logging.WARNING)


def _seed_everything(seed: int):
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def train(cfg: RunConfig, resume: bool = False, explicit: Sequence[str] = (),
          without_replay: bool = False) -> Dict[str, Any]:
    """Runs (or resumes) training as configured; returns the final counters and last evaluation.

    without_replay (with `resume`): the run's replay_buffer/ is gone, e.g. a run carried to a new machine by its
    checkpoint.pt alone; it goes on with an empty buffer that the restored policy refills first (`Run.restore`)."""
    if without_replay and not resume:
        raise cli.FlagError("--resume_without_replay continues a run: pass it with --resume")
    cfg, saved_json = resolve_logdir(cfg, resume, set(explicit))
    if without_replay:
        replay_dir = os.path.join(cfg.logdir, REPLAY_DIR)
        if os.path.isdir(replay_dir) and os.listdir(replay_dir):
            raise cli.FlagError(f"--resume_without_replay: {replay_dir} still holds a replay buffer; resume with "
                                "--resume alone, or move that folder away to start the buffer empty")
    _check_device(cfg.device)
    ckpt = checkpoints.load_checkpoint(os.path.join(cfg.logdir, CHECKPOINT_FILE)) if resume else None
    if ckpt is not None:
        checkpoints.check_checkpoint(ckpt, os.path.join(cfg.logdir, CHECKPOINT_FILE), task=cfg.task)
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    _seed_everything(cfg.seed)
    _quiet_libraries()
    run = build_run(cfg, ckpt, saved_json, without_replay=without_replay)
    if without_replay:  # the checkpoint now describes the empty buffer: a kill before the next one resumes plainly
        run.checkpoint()
    if run.counters["step"] >= cfg.total_steps or _TrainClock(run.counters).over(cfg.max_train_seconds):
        reason = (f"step {run.counters['step']} >= --total_steps {cfg.total_steps}"
                  if run.counters["step"] >= cfg.total_steps
                  else f"its training time is at --max_train_seconds {cfg.max_train_seconds:g}")
        print(f"{cfg.logdir}: already done ({reason}); nothing to do", flush=True)
        run.checkpoint()
        run.log.close()
        return {**run.counters, "last_eval": run.stats["last_eval"]}
    stopped = _loop(run)
    if stopped:
        print(f"stopped by signal at step {run.counters['step']}; checkpoint written, continue with --resume",
              flush=True)
        run.log.close()
        return {**run.counters, "last_eval": run.stats["last_eval"], "stopped": True}
    run.evaluate()
    result = run.stats["last_eval"]
    run.checkpoint()  # again, so the checkpoint's stats hold the final evaluation
    if cfg.train_physics_timestep:
        gap = write_transfer_gap(run, env_arguments(cfg, training=True))
        rel = gap["cost_of_transport_relative_gap"]
        print(f"transfer gap (the final actor at {cfg.train_physics_timestep * 1e3:g} ms vs the task's "
              f"{gap['eval_physics_timestep'] * 1e3:g} ms): CoT {'undefined' if rel is None else f'{rel:+.1%}'}, "
              f"goals {gap['at_train_physics_timestep']['success']} -> {gap['at_eval_physics_timestep']['success']};"
              f" {os.path.join(cfg.logdir, 'transfer_gap.json')}", flush=True)
    run.log.close()
    run.eval_env.close()
    cot = result.get("cost_of_transport")
    print(f"done: {run.counters['step']} steps, {run.counters['updates']} updates, {run.counters['episodes']} "
          f"episodes; final eval return {result.get('return', float('nan')):.3f}, distance "
          f"{result.get('distance', float('nan')):.3f} m, CoT {'undefined' if cot is None else f'{cot:.3f}'}; "
          f"outputs in {cfg.logdir}", flush=True)
    best = run.stats.get("best_eval")
    if best:
        best_cot = best.get("cost_of_transport")
        print(f"best evaluation by {best['criterion']}: step {best['step']}, return {best['return']:.3f}, CoT "
              f"{'undefined' if best_cot is None else f'{best_cot:.3f}'}, reached the goal {best['success']:.0%}; "
              f"its actor is {os.path.join(cfg.logdir, BEST_POLICY_FILE)}", flush=True)
    return {**run.counters, "last_eval": result}


class _StopFlag:
    """SIGINT / SIGTERM: finish the current batch, write a checkpoint, exit."""

    def __init__(self):
        self.requested = False
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, frame):
        if self.requested:  # second signal: stop now
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _progress_bar(run: Run):
    if not run.cfg.progress:
        return None
    from tqdm import tqdm
    return tqdm(total=run.cfg.total_steps, initial=run.counters["step"], unit="step", dynamic_ncols=True,
                mininterval=2.0, smoothing=0.05, desc=run.cfg.task)


def _show_progress(pbar, run: Run, n: int):
    if pbar is None:
        return
    pbar.update(n)
    ep, postfix = run.stats["last_episode"], {}
    if ep:
        cot = ep.get("cost_of_transport")
        postfix = {"ret": f"{ep['return']:.2f}", "dist": f"{ep['distance']:.2f}",
                   "CoT": "-" if cot is None else f"{cot:.2f}"}  # undefined until an episode moves forward
    if run.stats["last_losses"].get("alpha") is not None:
        postfix["alpha"] = f"{run.stats['last_losses']['alpha']:.3f}"
    postfix.update(eval_postfix(run.stats["last_eval"]))
    pbar.set_postfix(postfix, refresh=False)


def eval_postfix(last_eval) -> dict:
    """The last periodic evaluation for the progress bar (tqdm already shows steps/s and the time left): its mean
    CoT ("-" when no episode moved forward) and the share of its episodes that reached the goal."""
    if not last_eval:
        return {}
    cot, success = last_eval.get("cost_of_transport"), last_eval.get("success")
    out = {"eval_CoT": "-" if cot is None else f"{cot:.2f}"}
    if success is not None:
        out["goals"] = f"{100 * success:.0f}%"
    return out


class _TrainClock:
    """Training wall-clock in `counters["train_seconds"]`, summed over resumes, evaluations excluded."""

    def __init__(self, counters):
        self.counters = counters
        self._last = time.perf_counter()

    def tick(self):
        now = time.perf_counter()
        self.counters["train_seconds"] += now - self._last
        self._last = now

    def exclude(self, seconds: float):
        """Evaluation time is measurement, not training: skip it."""
        self._last += seconds

    def over(self, limit: float) -> bool:
        return bool(limit) and self.counters["train_seconds"] >= limit

    def next_multiple(self, period: float):
        return (self.counters["train_seconds"] // period + 1) * period if period else None


def _loop(run: Run) -> bool:
    """Collect, store, learn, evaluate and checkpoint until --total_steps or a stop signal. True when stopped."""
    cfg, counters = run.cfg, run.counters
    learning_starts = cfg.learner.learning_starts
    collector = make_collector(run)
    cat_on = cat_active(cfg, counters["step"])
    pbar = _progress_bar(run)
    t_start, step_start = time.time(), counters["step"]
    timing = {"collect": 0.0, "learn": 0.0}  # seconds waiting for batches / in gradient steps + weight sync
    every = lambda period: (counters["step"] // period + 1) * period
    next_ckpt = every(cfg.checkpoint_every)
    next_eval = every(cfg.eval_every) if cfg.eval_every else None
    clock = _TrainClock(counters)
    next_timed_eval = clock.next_multiple(cfg.eval_every_seconds)
    stop = _StopFlag()
    try:
        with stop:
            batches = iter(collector)
            while True:
                t0 = time.perf_counter()
                batch = next(batches, None)
                timing["collect"] += time.perf_counter() - t0
                if batch is None:
                    break
                n = run.add_batch(batch.reshape(-1))
                # SB3 trains after every step once num_timesteps > learning_starts: utd gradient steps per step.
                n_updates = int(round(max(0, counters["step"] - learning_starts) * cfg.learner.utd_ratio)) \
                    - counters["updates"] - counters["skipped_updates"]
                if counters["refill_rows"]:  # resumed without its replay buffer: no updates on a few rows
                    if len(run.rb) < counters["refill_rows"]:
                        counters["skipped_updates"] += max(0, n_updates)
                        n_updates = 0
                    else:
                        counters["refill_rows"] = 0
                if n_updates > 0:
                    t0 = time.perf_counter()
                    losses = run.learn(n_updates)
                    collector.update_policy_weights_()
                    timing["learn"] += time.perf_counter() - t0
                    elapsed = max(time.time() - t_start, 1e-9)
                    run._log("update", steps_per_s=(counters["step"] - step_start) / elapsed,
                             buffer_size=len(run.rb), time_collect=timing["collect"], time_learn=timing["learn"],
                             learner_share=timing["learn"] / elapsed, **losses)
                _show_progress(pbar, run, n)
                clock.tick()
                finished = counters["step"] >= cfg.total_steps or clock.over(cfg.max_train_seconds)
                if next_eval is not None and counters["step"] >= next_eval and not finished:
                    clock.exclude(run.evaluate())
                    next_eval = every(cfg.eval_every)
                if next_timed_eval is not None and counters["train_seconds"] >= next_timed_eval and not finished:
                    clock.exclude(run.evaluate())
                    next_timed_eval = clock.next_multiple(cfg.eval_every_seconds)
                if counters["step"] >= next_ckpt or finished or stop.requested:
                    run.checkpoint()
                    next_ckpt = every(cfg.checkpoint_every)
                if finished or stop.requested:
                    break
                if not cat_on and cat_active(cfg, counters["step"]):
                    # --torque_limit_termination_start reached: the training environments from here on end an
                    # episode at a torque limit; the replay buffer keeps what came before.
                    collector.shutdown()
                    collector = make_collector(run)
                    batches, cat_on = iter(collector), True
                    run._log("cat_start", buffer_size=len(run.rb))
    finally:
        collector.shutdown()
        if pbar is not None:
            pbar.close()
    return stop.requested
