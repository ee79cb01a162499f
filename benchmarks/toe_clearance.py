"""Is the toe clearance what stops the trot on rough ground? The tuned constant gait on level ground and on the
robustness benchmark's rough_6cm at swing clearances b (the planner's vertical ellipse radius, eq. 4; the paper's
section 3.2 fixes it at 0.04 m), 10 seeded episodes (100-109) each, 5 kHz.

    PATH=$HOME/venv/bin:$PATH MUJOCO_GL=egl python benchmarks/toe_clearance.py 0.04,0.06,0.08

Prints the goal rate, the fall rate, the CoT over the episodes that reached the goal and each episode's agent steps.
"""
import json
import os
import sys

import numpy as np

from laelaps_dmc import suite

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
gait = np.asarray(json.load(open(os.path.join(ROOT, "agents", "tuned_gait", "gait.json")))["action"], float)
if len(sys.argv) != 2:
    sys.exit("usage: python benchmarks/toe_clearance.py B1,B2,...  (toe clearances b [m], e.g. 0.04,0.06,0.08)")
try:
    clearances = [float(v) for v in sys.argv[1].split(",")]
except ValueError:
    sys.exit(f"toe clearances {sys.argv[1]!r} must be comma-separated numbers in metres, e.g. 0.04,0.06,0.08")
for b in clearances:
    for task, kwargs in (("trot_energy", {}), ("rough_trot_energy", {"amplitude": 0.06})):
        goals, falls, cots, steps = [], [], [], []
        for seed in range(100, 110):
            try:
                env = suite.load("laelaps", task, task_kwargs={"random": seed, "b": b, **kwargs})
            except ValueError as e:  # e.g. a negative clearance: the planner names the bad value
                sys.exit(str(e))
            timestep, n = env.reset(), 0
            while not timestep.last():
                timestep, n = env.step(gait), n + 1
            m = env.task.metrics
            goals.append(bool(m["success"]))
            falls.append(bool(m["fallen"]))
            if m["success"]:
                cots.append(float(m["cost_of_transport"]))
            steps.append(n)
        cot = f"{np.mean(cots):.3f}" if cots else "n/a"  # over the episodes that reached the goal
        print(f"b {b:.2f} m, {task} {kwargs}: goals {np.mean(goals):.0%}, falls {np.mean(falls):.0%}, CoT {cot}, "
              f"agent steps {steps}", flush=True)
