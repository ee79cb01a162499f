"""Environment steps per second of the whole SAC training loop against pure environment stepping.

    MUJOCO_GL=egl python benchmarks/train_throughput.py                 # --num_workers 1 and 2, 400 steps each
    MUJOCO_GL=egl python benchmarks/train_throughput.py --steps 1000 --workers 1
    MUJOCO_GL=egl python benchmarks/train_throughput.py --workers 2 --collection sync async --skip_pure

For each worker count it measures
  * pure:  the collector alone (uniformly random actions, no learner), env steps/s;
  * loop:  `laelaps_dmc.train.train` itself (collection + one gradient step per env step + replay + logging), env
           steps/s after learning has started, read from its metrics.csv;
and prints loop / pure (1.0 = the learner is free), 1 - loop / pure, and the share of the loop's wall time spent in
gradient steps (+ replay sampling + weight sync) measured inside the loop (metrics.csv `time_learn`).
The target is a learner share <= 25 % at one update per step. Not a test: the numbers depend on the machine
and on what else runs on it.
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import torch  # noqa: E402

from laelaps_dmc.learning import agent  # noqa: E402
from laelaps_dmc import train
from laelaps_dmc.config import LearnerConfig, RunConfig  # noqa: E402


def pure_rate(task, workers, steps, frames_per_batch, task_kwargs):
    """The collector with the same (untrained, stochastic) actor and no learner."""
    from laelaps_dmc.learning.torchrl_env import make_env
    env = make_env(task, 0, task_kwargs=task_kwargs)
    actor, _ = agent.make_agent(env)
    env.close()
    collector = agent.make_collector(agent.env_factory(task, None, task_kwargs=task_kwargs), actor,
                                     num_workers=workers, frames_per_batch=frames_per_batch, init_random_frames=0,
                                     seed=0)
    it = iter(collector)
    next(it)  # worker start-up and first resets
    t0, n = time.perf_counter(), 0
    while n < steps:
        n += next(it).numel()
    rate = n / (time.perf_counter() - t0)
    collector.shutdown()
    return rate


def loop_rate(task, workers, steps, frames_per_batch, task_kwargs, learning_starts, threads, async_collection=False):
    with tempfile.TemporaryDirectory() as tmp:
        # The paper's SAC (the dataclass defaults) with this benchmark's collection settings.
        cfg = RunConfig(task=task, seed=0, total_steps=learning_starts + frames_per_batch + steps, num_workers=workers,
                        frames_per_batch=frames_per_batch, async_collection=async_collection, eval_every=0,
                        eval_episodes=1, checkpoint_every=10**9, torch_threads=threads, progress=False,
                        logdir=os.path.join(tmp, "run"), task_kwargs=task_kwargs,
                        learner=LearnerConfig(learning_starts=learning_starts))
        train.train(cfg)
        with open(os.path.join(tmp, "run", "metrics.csv"), newline="") as f:
            rows = [r for r in csv.DictReader(f) if r["kind"] == "update"]
    first, last = rows[0], rows[-1]  # from the first update block on (the learner is running)
    wall = float(last["wall_time"]) - float(first["wall_time"])
    rate = (int(last["step"]) - int(first["step"])) / wall
    share = (float(last["time_learn"]) - float(first["time_learn"])) / wall  # measured inside the loop
    return rate, int(last["updates"]) - int(first["updates"]), share


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="trot_energy")
    parser.add_argument("--steps", type=int, default=400, help="measured env steps per configuration")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--frames_per_batch", type=int, default=10)
    parser.add_argument("--learning_starts", type=int, default=100)
    parser.add_argument("--torch_threads", type=int, default=0)
    parser.add_argument("--collection", nargs="+", default=["sync"], choices=["sync", "async"],
                        help="sync: collect, then update (MultiSyncCollector); async: --async_collection "
                             "(MultiAsyncCollector, workers collect while the learner updates; needs workers >= 2)")
    parser.add_argument("--skip_pure", action="store_true", help="measure the training loop only")
    args = parser.parse_args()
    task_kwargs = {}
    print(f"task {args.task}, {args.steps} steps per configuration, frames_per_batch {args.frames_per_batch}, "
          f"torch threads {args.torch_threads or torch.get_num_threads()}, {os.cpu_count()} CPUs")
    results = []
    for workers in args.workers:
        pure = None if args.skip_pure else pure_rate(args.task, workers, args.steps, args.frames_per_batch, task_kwargs)
        for mode in args.collection:
            if mode == "async" and workers < 2:
                continue
            loop, updates, share = loop_rate(args.task, workers, args.steps, args.frames_per_batch, task_kwargs,
                                             args.learning_starts, args.torch_threads, mode == "async")
            results.append((workers, mode, pure, loop, updates))
            versus = "" if pure is None else (f", pure env {pure:6.2f} steps/s, loop/pure {loop / pure:.3f} "
                                              f"(1 - ratio {1 - loop / pure:.1%})")
            print(f"num_workers={workers} {mode}: training loop {loop:6.2f} steps/s ({updates} updates){versus}; "
                  f"time in gradient steps {share:.1%} of the loop", flush=True)
    base = results[0]
    for workers, mode, pure, loop, _ in results[1:]:
        print(f"num_workers={workers} {mode} vs num_workers={base[0]} {base[1]}: loop x{loop / base[3]:.2f}"
              + ("" if pure is None or base[2] is None else f", pure x{pure / base[2]:.2f}"))


if __name__ == "__main__":
    main()
