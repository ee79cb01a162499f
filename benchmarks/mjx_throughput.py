"""Agent steps per second of the batched MJX backend against the batch size N, next to the MuJoCo path.

    python benchmarks/mjx_throughput.py [--num_envs 1,16,64,256] [--precision float64|float32] [--steps 2]
        [--mujoco_steps 10] [--json out.json]

For each N: builds `laelaps_dmc.mjx.backend.BatchedTrot("trot_energy", N)`, times the first agent step (its compilation
included) and then `--steps` agent steps of the nominal trot (random actions are not needed: the cost of a step
hardly depends on the action), and reports agent steps/s = N / seconds per batched step, and physics steps/s
(x 2500). The MuJoCo path is one composer env (`suite.load`, the C fast path) stepping the same action.
Prints a markdown table naming the JAX device and precision; `--json` writes the rows.

One precision per process: float64 turns on jax_enable_x64 for the whole process.
"""

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np


def _mujoco_rate(task: str, steps: int) -> float:
    from laelaps_dmc import suite
    env = suite.load("laelaps", task, task_kwargs={"random": 0})
    env.reset()
    action = env.task.nominal_action
    env.step(action)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        ts = env.step(action)
        times.append(time.perf_counter() - t0)
        if ts.last():
            env.reset()
    return 1.0 / statistics.median(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="trot_energy")
    parser.add_argument("--num_envs", default="1,16,64,256")
    parser.add_argument("--precision", choices=("float64", "float32"), default="float64")
    parser.add_argument("--steps", type=int, default=2, help="timed agent steps per N (after the compiling one)")
    parser.add_argument("--mujoco_steps", type=int, default=10)
    parser.add_argument("--json", default="")
    args = parser.parse_args()

    import jax
    if args.precision == "float64":
        jax.config.update("jax_enable_x64", True)
    from laelaps_dmc.mjx import backend as lmjx

    device = jax.devices()[0]
    device_name = f"{device.platform}:{getattr(device, 'device_kind', '')}".rstrip(":")
    host = f"{platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs"
    mujoco_rate = _mujoco_rate(args.task, args.mujoco_steps)
    rows = []
    for n in (int(v) for v in args.num_envs.split(",")):
        t0 = time.perf_counter()
        env = lmjx.BatchedTrot(args.task, num_envs=n, seed=0, float64=args.precision == "float64")
        build = time.perf_counter() - t0
        action = np.tile(lmjx.NOMINAL_ACTION, (n, 1))
        t0 = time.perf_counter()
        jax.block_until_ready(env.step(action))
        first = time.perf_counter() - t0
        times = []
        for _ in range(args.steps):
            t0 = time.perf_counter()
            jax.block_until_ready(env.step(action))
            times.append(time.perf_counter() - t0)
        per_step = statistics.median(times)
        row = {"num_envs": n, "precision": args.precision, "device": device_name, "build_s": round(build, 2),
               "first_step_s": round(first, 2), "batched_step_s": round(per_step, 3),
               "agent_steps_per_s": round(n / per_step, 2),
               "physics_steps_per_s": round(n * env.static.ticks_per_step * env.static.substeps_per_tick / per_step),
               "mujoco_agent_steps_per_s": round(mujoco_rate, 2)}
        rows.append(row)
        print(json.dumps(row), flush=True)
        del env
    print(f"\nMJX ({args.precision}) on {device_name} ({host}); MuJoCo path: one composer env on the same host, "
          f"{mujoco_rate:.1f} agent steps/s\n")
    print("| N | first step (compile + run) [s] | batched agent step [s] | agent steps/s | physics steps/s | "
          "vs MuJoCo path |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['num_envs']} | {r['first_step_s']:.1f} | {r['batched_step_s']:.2f} | {r['agent_steps_per_s']:.2f} | "
              f"{r['physics_steps_per_s']:,} | {r['agent_steps_per_s'] / mujoco_rate:.2f}x |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"host": host, "device": device_name, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
