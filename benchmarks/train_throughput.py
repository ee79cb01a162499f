"""Environment steps per second of the whole SAC training loop against pure environment stepping (issue 4).

    MUJOCO_GL=egl python benchmarks/train_throughput.py                 # --num_workers 1 and 2, 400 steps each
    MUJOCO_GL=egl python benchmarks/train_throughput.py --steps 1000 --workers 1

For each worker count it measures
  * pure:  the collector alone (uniformly random actions, no learner), env steps/s;
  * loop:  `laelaps_dmc.train.train` itself (collection + one gradient step per env step + replay + logging), env
           steps/s after learning has started, read from its metrics.csv;
and prints loop / pure (1.0 = the learner is free), 1 - loop / pure, and the share of the loop's wall time spent in
gradient steps (+ replay sampling + weight sync) measured inside the loop (metrics.csv `time_learn`).
The issue's target is a learner share <= 25 % at one update per step. Not a test: the numbers depend on the machine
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

from laelaps_dmc import agent, train  # noqa: E402


def pure_rate(task, workers, steps, frames_per_batch, task_kwargs):
    """The collector with the same (untrained, stochastic) actor and no learner."""
    from laelaps_dmc.torchrl_env import make_env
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


def loop_rate(task, workers, steps, frames_per_batch, task_kwargs, learning_starts, threads):
    with tempfile.TemporaryDirectory() as tmp:
        cfg = {"task": task, "seed": 0, "buffer_size": 100_000, "batch_size": 256, "lr": 3e-4, "gamma": 0.99,
               "tau": 0.005, "learning_starts": learning_starts, "utd_ratio": 1.0, "alpha_init": 1.0,
               "target_entropy": -12.0, "hidden_sizes": [256, 256], "activation": "relu", "task_kwargs": task_kwargs,
               "environment_kwargs": {}, "total_steps": learning_starts + frames_per_batch + steps,
               "num_workers": workers, "eval_every": 0, "eval_episodes": 1, "checkpoint_every": 10**9,
               "device": "cpu", "torch_threads": threads, "frames_per_batch": frames_per_batch, "progress": False,
               "logdir": os.path.join(tmp, "run"), "resume": False, "explicit": []}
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
    args = parser.parse_args()
    task_kwargs = {}
    print(f"task {args.task}, {args.steps} steps per configuration, frames_per_batch {args.frames_per_batch}, "
          f"torch threads {args.torch_threads or torch.get_num_threads()}, {os.cpu_count()} CPUs")
    results = []
    for workers in args.workers:
        pure = pure_rate(args.task, workers, args.steps, args.frames_per_batch, task_kwargs)
        loop, updates, share = loop_rate(args.task, workers, args.steps, args.frames_per_batch, task_kwargs,
                                  args.learning_starts, args.torch_threads)
        results.append((workers, pure, loop, updates))
        print(f"num_workers={workers}: pure env {pure:6.2f} steps/s, training loop {loop:6.2f} steps/s "
              f"({updates} updates), loop/pure {loop / pure:.3f} (1 - ratio {1 - loop / pure:.1%}); time in "
              f"gradient steps {share:.1%} of the loop", flush=True)
    if len(results) > 1:
        base_pure, base_loop = results[0][1], results[0][2]
        for workers, pure, loop, _ in results[1:]:
            print(f"num_workers={workers} vs {results[0][0]}: pure x{pure / base_pure:.2f}, loop x{loop / base_loop:.2f}")


if __name__ == "__main__":
    main()
