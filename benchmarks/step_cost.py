"""Cost of one agent step against raw MuJoCo on the same model and state (the speed target: ratio <= 1.10).

    MUJOCO_GL=egl python benchmarks/step_cost.py [--task trot_energy] [--repeats 15]

Measures, interleaved and from the same restored MuJoCo state each time:
  * `env.step(nominal_action)` on the fast path (planner, PV control, energy sampling and observables on);
  * `mujoco.mj_step(model, data, nstep=2500)` (raw, the torques left as they were);
  * `env.step` on the per-substep composer path (`fast_path=False`), for reference;
and also the reset time and agent steps per second. Prints medians and the ratio fast / raw.
"""

import argparse
import statistics
import time

import mujoco
import numpy as np

from laelaps_dmc import suite


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="trot_energy")
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()

    envs = {name: suite.load("laelaps", args.task, task_kwargs={"random": 0},
                             environment_kwargs={"fast_path": fast})
            for name, fast in (("fast", True), ("per_substep", False))}
    action = envs["fast"].task.nominal_action
    snapshots = {}
    for name, env in envs.items():
        env.reset()
        for _ in range(4):  # walk into the gait so contacts are representative
            env.step(action)
        model, data = env.physics.model.ptr, env.physics.data.ptr
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, data, state, spec)
        snapshots[name] = (model, data, spec, state)

    n_sub = envs["fast"].task.physics_steps_per_control_step
    times = {"fast": [], "per_substep": [], "raw": []}
    for _ in range(args.repeats):
        for name in ("fast", "raw", "per_substep"):
            env = envs["fast" if name == "raw" else name]
            model, data, spec, state = snapshots["fast" if name == "raw" else name]
            mujoco.mj_setState(model, data, state, spec)
            mujoco.mj_forward(model, data)
            t0 = time.perf_counter()
            if name == "raw":
                mujoco.mj_step(model, data, n_sub)
            else:
                env.step(action)
            times[name].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}

    env = envs["fast"]
    reset_times = []
    for _ in range(5):
        t0 = time.perf_counter()
        env.reset()
        reset_times.append(time.perf_counter() - t0)

    print(f"task {args.task}: {n_sub} physics steps per agent step, {args.repeats} interleaved repeats (medians)")
    print(f"  raw mj_step(nstep={n_sub}):  {1e3 * med['raw']:7.2f} ms")
    print(f"  env.step, fast path:        {1e3 * med['fast']:7.2f} ms   ratio {med['fast'] / med['raw']:.3f}"
          f"   ({1 / med['fast']:.1f} agent steps/s)")
    print(f"  env.step, per-substep path: {1e3 * med['per_substep']:7.2f} ms   ratio {med['per_substep'] / med['raw']:.3f}")
    print(f"  reset: {1e3 * statistics.median(reset_times):.2f} ms")


if __name__ == "__main__":
    main()
