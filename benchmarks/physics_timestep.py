"""How coarse may the physics step be for training? The gait's and the agents' results at 0.2 (the paper's 5 kHz),
0.25, 0.4 and 0.5 ms, and the wall-clock of an agent step.

    python benchmarks/physics_timestep.py --output benchmarks/results/physics_timestep_10exact.json
    python benchmarks/physics_timestep.py --episodes 20 --replicates 3 --output benchmarks/results/physics_timestep.json

For each physics timestep and each policy (the nominal gait, the tuned gait, the shipped agents on their tasks): 10
seeded episodes (seeds 100-109, the evaluation seeds; or the published protocol with --episodes 20 --replicates 3) -> CoT, speed, success, and each one's relative change from
0.2 ms; then the median wall-clock of one agent step (the nominal action, after a warm-up) at each timestep. The
controller (500 Hz) and the agent (2 Hz) keep their rates: only the substeps per PV tick change (10, 8, 5, 4).
A timestep qualifies for training when every policy's CoT and speed stay within 2 % of 0.2 ms and its success rate
is unchanged; every evaluation and published number stays at 0.2 ms whatever training uses.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from laelaps_dmc import evaluate, suite

TIMESTEPS = (0.0002, 0.00025, 0.0004, 0.0005)
POLICIES = [("trot_energy", "nominal"), ("trot_energy", "constant:agents/tuned_gait/gait.json"),
            ("trot", "agents/trot/policy.pt"), ("trot_energy", "agents/trot_energy/policy.pt"),
            ("trot_mech_energy", "agents/trot_mech_energy/policy.pt"),
            ("trot_joint_accel", "agents/trot_joint_accel/policy.pt")]


def step_seconds(physics_timestep: float, steps: int = 20) -> float:
    """Median wall-clock of one agent step [s] (the nominal action) at `physics_timestep`."""
    env = suite.load("laelaps", "trot_energy", task_kwargs={"physics_timestep": physics_timestep, "random": 0,
                                                             "time_limit": 1000.0, "goal_distance": 1000.0})
    env.reset()
    action = env.task.nominal_action
    env.step(action)  # warm-up
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        ts = env.step(action)
        times.append(time.perf_counter() - t0)
        if ts.last():
            env.reset()
    return float(np.median(times))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", default=None, help="write the rows as JSON here (one row at a time)")
    ap.add_argument("--episodes", type=int, default=10, help="seeds per policy (from 100)")
    ap.add_argument("--replicates", type=int, default=1, help="perturbed starts per seed (the published protocol: "
                    "--episodes 20 --replicates 3)")
    ap.add_argument("--num_workers", type=int, default=2)
    args = ap.parse_args(argv)
    rows = []
    for dt in TIMESTEPS:
        for task, spec in POLICIES:
            r = evaluate.evaluate(task, spec, args.episodes, 100, task_kwargs={"physics_timestep": dt},
                                  num_workers=args.num_workers, replicates=args.replicates,
                                  perturbation=evaluate.PUBLISHED["perturbation"] if args.replicates > 1 else 0.0)
            s = r["summary"]
            rows.append({"physics_timestep": dt, "task": task, "policy": spec,
                         "cost_of_transport": s["cost_of_transport"]["mean"], "speed": s["speed"]["mean"],
                         "success": s["success"]["mean"], "ci95_cost_of_transport": r["ci95"]["cost_of_transport"]})
            print(rows[-1], flush=True)
            if args.output:
                _write(args.output, {"rows": rows})
    timing = {str(dt): step_seconds(dt) for dt in TIMESTEPS}
    base = {(r["task"], r["policy"]): r for r in rows if r["physics_timestep"] == TIMESTEPS[0]}
    print("| physics step | agent step (median) | speed-up | worst CoT change | worst speed change | success "
          "changed |")
    print("|---|---|---|---|---|---|")
    verdict = {}
    for dt in TIMESTEPS:
        these = [r for r in rows if r["physics_timestep"] == dt]
        d_cot = max(abs(r["cost_of_transport"] / base[(r["task"], r["policy"])]["cost_of_transport"] - 1)
                    for r in these)
        d_speed = max(abs(r["speed"] / base[(r["task"], r["policy"])]["speed"] - 1) for r in these)
        success = any(r["success"] != base[(r["task"], r["policy"])]["success"] for r in these)
        verdict[str(dt)] = {"max_rel_cot": d_cot, "max_rel_speed": d_speed, "success_changed": success,
                            "qualifies": d_cot <= 0.02 and d_speed <= 0.02 and not success}
        print(f"| {dt * 1e3:g} ms | {timing[str(dt)] * 1e3:.1f} ms | {timing[str(TIMESTEPS[0])] / timing[str(dt)]:.2f}x "
              f"| {100 * d_cot:.1f} % | {100 * d_speed:.1f} % | {success} |")
    if args.output:
        _write(args.output, {"rows": rows, "step_seconds": timing, "verdict": verdict})
    return 0


def _write(path, data):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path + ".tmp", "w") as fh:
        json.dump(data, fh, indent=1, allow_nan=False)
    os.replace(path + ".tmp", path)


if __name__ == "__main__":
    sys.exit(main())
