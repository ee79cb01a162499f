"""Is the solver a lever for a cheaper agent step? Newton's iterations per physics step, the step time under looser
solver settings, MuJoCo's own timers, and where a cProfile of 10 agent steps spends its time.

    MUJOCO_GL=egl python benchmarks/solver_check.py

trot_energy, seed 0, the nominal gait; 12 agent steps per setting (median time), at 0.2 and 0.4 ms.
"""

import cProfile
import os
import pstats
import statistics
import sys
import time

import mujoco
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from laelaps_dmc import suite  # noqa: E402


def _env(dt):
    return suite.load("laelaps", "trot_energy", task_kwargs={"physics_timestep": dt, "random": 0,
                                                             "time_limit": 1000.0, "goal_distance": 1000.0})


def probe(dt, tolerance, iterations, steps=12):
    """(median agent-step time [s], mean solver iterations on the sampled steps, trunk position after the steps)."""
    env = _env(dt)
    env.physics.model.opt.tolerance, env.physics.model.opt.iterations = tolerance, iterations
    env.reset()
    times, niter = [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        env.step(env.task.nominal_action)
        times.append(time.perf_counter() - t0)
        niter.append(int(env.physics.data.solver_niter[0]))
    return statistics.median(times), float(np.mean(niter)), env.physics.data.qpos[:3].copy()


def main() -> int:
    for dt in (0.0002, 0.0004):
        ref = None
        for tolerance, iterations in ((1e-8, 100), (1e-6, 100), (1e-8, 4), (1e-8, 2)):
            t, n, pos = probe(dt, tolerance, iterations)
            ref = pos if ref is None else ref
            print(f"dt {dt * 1e3:g} ms, tolerance {tolerance:g}, iterations {iterations}: {t:.3f} s per agent step, "
                  f"{n:.1f} solver iterations, trunk position equal to the default's: {np.array_equal(pos, ref)}")
    env = _env(0.0002)
    env.reset()
    env.step(env.task.nominal_action)
    d = env.physics.data.ptr
    for i in range(len(d.timer)):
        d.timer[i].duration, d.timer[i].number = 0, 0
    env.step(env.task.nominal_action)
    for name in sorted(n for n in dir(mujoco.mjtTimer) if n.startswith("mjTIMER")):
        timer = d.timer[int(getattr(mujoco.mjtTimer, name))]
        if timer.number:
            print(f"{name}: {timer.duration / timer.number * 1e6:.2f} us per call")
    profile = cProfile.Profile()
    profile.enable()
    for _ in range(10):
        env.step(env.task.nominal_action)
    profile.disable()
    pstats.Stats(profile).sort_stats("tottime").print_stats(8)
    return 0


if __name__ == "__main__":
    sys.exit(main())
