"""Measurements behind BUILD_NOTES.md's solver settings and PV gains.

    MUJOCO_GL=egl python benchmarks/model_checks.py

Prints, for a 10 s nominal trot on the Floor:
  * the knee-loop gap (max over the run) for the chosen loop `solref` and for MuJoCo's default;
  * the toe tracking error of the PV controllers against the planner's ellipse (RMS and max, per phase);
  * raw physics cost per agent step for noslip 0 (chosen) and 5 (composer's default), Euler vs implicitfast.
"""

import time

import mujoco
import numpy as np

from laelaps_dmc.control import kinematics
from laelaps_dmc import suite
from laelaps_dmc.env.environment import LaelapsEnvironment


def _env(loop_solref=None, option=None, **task_kwargs):
    task = suite.build_task("trot_energy", init_yaw_noise=0.0, **task_kwargs)
    if loop_solref is not None:
        for eq in task.robot.knee_loops:
            eq.solref = loop_solref
    for k, v in (option or {}).items():
        setattr(task.arena.mjcf_model.option, k, v)
    return LaelapsEnvironment(task)


def trot(seconds=10.0, loop_solref=None, option=None, **task_kwargs):
    env = _env(loop_solref, option, **task_kwargs)
    env.reset()
    robot = env.task.robot
    task = env.task
    gaps, errors, swing_flags = [], [], []

    def on_tick(physics):
        gaps.append(max(np.linalg.norm(physics.bind(a).xpos - physics.bind(b).xpos) for a, b in robot.knee_loop_sites))
        k = task._tick - 1  # the tick that just ran  # pylint: disable=protected-access
        t = (task._tick_count + k) * task.pv_timestep  # pylint: disable=protected-access
        x0, y0, a = task.last_action.reshape(4, 3).T
        tx, ty, _, _, swing = task.planner.toe_targets(np.array(t + task.pv_timestep), x0, y0, a)
        q = physics.bind(robot.actuated_joints).qpos
        fx, fy = kinematics.forward(q[0::2], q[1::2])
        errors.append(np.hypot(fx - tx, fy - ty))
        swing_flags.append(swing)

    env.add_tick_callback(on_tick)
    t0 = time.perf_counter()
    for _ in range(int(seconds / task.control_timestep)):
        env.step(task.nominal_action)
    wall = time.perf_counter() - t0
    return np.array(gaps), np.array(errors), np.array(swing_flags), wall, env


def raw_cost(option):
    env = _env(option=option)
    env.reset()
    for _ in range(4):
        env.step(env.task.nominal_action)
    m, d = env.physics.model.ptr, env.physics.data.ptr
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    times = []
    for _ in range(7):
        mujoco.mj_setState(m, d, state, spec)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, 2500)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main():
    gaps, errors, swing, wall, env = trot()
    print(f"nominal trot 10 s: distance {env.task.metrics['distance']:.3f} m, "
          f"CoT {env.task.metrics['cost_of_transport']:.3f}")
    print(f"knee-loop gap, solref (0.0004, 1): max {1e3 * gaps.max():.4f} mm")
    gaps_default, *_ = trot(seconds=2.0, loop_solref=[0.02, 1])
    print(f"knee-loop gap, MuJoCo default solref (0.02, 1): max {1e3 * gaps_default.max():.3f} mm (2 s)")
    print(f"toe tracking error: RMS {1e3 * np.sqrt(np.mean(errors**2)):.2f} mm, max {1e3 * errors.max():.2f} mm; "
          f"swing RMS {1e3 * np.sqrt(np.mean(errors[swing]**2)):.2f} mm, "
          f"stance RMS {1e3 * np.sqrt(np.mean(errors[~swing]**2)):.2f} mm")
    for label, option in (("noslip 0, implicitfast, pyramidal (chosen)", {}),
                          ("noslip 5 (composer default)", {"noslip_iterations": 5}),
                          ("Euler integrator", {"integrator": "Euler"}),
                          ("elliptic cone", {"cone": "elliptic"})):
        print(f"raw mj_step x2500, {label}: {raw_cost(option):.1f} ms")


if __name__ == "__main__":
    main()
