"""Where must the PV gains of `trot_energy_gains` stop? The gain box from what must never happen, not from tracking.

    MUJOCO_GL=egl python benchmarks/gain_box.py --output benchmarks/results/gain_box.json
    MUJOCO_GL=egl python benchmarks/gain_box.py --points 5 --seeds 0 --output /tmp/gain_box.json   # a quick look

Each run is one episode of `trot_energy_gains` (`--seconds` long, the goal out of reach so nothing ends it early
but a fall) under a constant action: a gait of `GAITS` and the four gains (Kp, Kv of the hips, Kp, Kv of the
knees). An observer after every 2 ms control tick records the events a gain setting must never cause:

  * `fall`: the episode's fall test (trunk low or tilted, or off the track);
  * `joint_limit`: an actuated joint (hip, knee motor) within `LIMIT_MARGIN` of its range's end;
  * `torque_limit`: a PV torque at the actuator's saturation (|tau| >= the limit; the law clips there);
  * `swing_contact`: a toe touching the ground in the middle of its swing (the middle `SWING_MIDDLE` of T_sw, when it
    must be in the air): the toe drags or stubs;
  * `growing_oscillation`: the tick-to-tick torque change, a measure of chatter, larger over the last third of the
    run than `GROWTH` times the second third (the first third settles from the standing start);

and, for information, the joints' RMS tracking error [rad] (a softer loop tracks worse; that is allowed).

Falls, joint-limit hits and growing oscillation count absolutely, over the whole run. Torque saturation and
mid-swing toe contact are counted after the standing start's first gait cycle (`TaskConfig.steady_tick`, T_step = 1 s: the actuation report's and `torque_limit_share`'s window): the settling from
the standing start saturates the motors at any gains, the trot after it need not. They count as events where their
share of those ticks exceeds the default gains' share for the same gait and seed by more than `RATE_MARGIN`: a gain
setting must not make them worse. (At the defaults, 8 s, seed 0, the shares after the first cycle are 0 % and 2.1 %
on the nominal gait, 0.5 % and 0 % on the tuned one; the box's centre drags a toe on 34 % of its mid-swing ticks at
any gains, which is its gait's doing.)

Two sweeps. **One gain at a time**: each gain over `--points` log-spaced values from `WIDE_LOWER` to `WIDE_UPPER`
(a decade either side of the default), the other three at the defaults, every gait and seed: a gain's edge is the
last value on each side of the default at which no run had any event. **The corners** of the box those edges make
(16 corners x every gait and seed): the box holds only if no corner has an event either; the report says which
events, where.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from typing import Dict, List, Sequence

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from laelaps_dmc import suite  # noqa: E402
from laelaps_dmc.control import kinematics  # noqa: E402
from laelaps_dmc.control.controller import GAIN_LOWER, GAIN_NAMES, GAIN_UPPER  # noqa: E402

#: Gains in the task's action order (Kp_hip, Kv_hip, Kp_knee, Kv_knee) and the defaults (TaskConfig.kp, kv).
DEFAULT = np.array([2000.0, 40.0, 2000.0, 60.0])
#: The sweep's range, about a decade either side of the defaults [N m/rad, N m s/rad].
WIDE_LOWER = np.array([200.0, 4.0, 200.0, 6.0])
WIDE_UPPER = np.array([20000.0, 400.0, 20000.0, 600.0])
LIMIT_MARGIN = 1e-3  # rad
SWING_MIDDLE = (0.2, 0.8)  # of T_sw
GROWTH = 2.0
RATE_MARGIN = 0.01  # of the ticks
TUNED_GAIT = os.path.join(os.path.dirname(HERE), "agents", "tuned_gait", "gait.json")
EVENTS = ("fall", "joint_limit", "torque_limit", "swing_contact", "growing_oscillation")


def gaits() -> Dict[str, np.ndarray]:
    """The gaits every gain setting is tried with: the nominal, the tuned and the eq. (10) box's centre."""
    env = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0})
    spec = env.action_spec()
    with open(TUNED_GAIT) as f:
        tuned = np.asarray(json.load(f)["action"], float)
    return {"nominal": np.asarray(env.task.nominal_action, float), "tuned": tuned,
            "box_centre": (spec.minimum + spec.maximum) / 2}


class Observer:
    """The events of one run, from a tick callback (it reads the physics and changes nothing)."""

    def __init__(self, env, gait: np.ndarray):
        task = env.task
        self.task, self.physics = task, env.physics
        self.joints = env.physics.bind(task.robot.actuated_joints)
        self.ranges = np.array(self.joints.range)
        self.act = env.physics.bind(task.robot.actuators)
        self.limit = task.controller.torque_limit
        self.toe_order = list(np.array(env.physics.bind(task.robot.toes).element_id).ravel())
        self.planner, self.pv = task.planner, task.pv_timestep
        self.x0, self.y0, self.a = gait.reshape(4, 3).T
        self.tick = 0
        self.steady_tick = task.config.steady_tick  # 0-based index of the first tick after the first gait cycle
        self.steady_ticks = 0
        self.events = {e: 0 for e in EVENTS}
        self.tau_prev, self.chatter, self.sq_err = None, [], []

    def __call__(self, physics):
        t = self.tick * self.pv
        steady = self.tick >= self.steady_tick
        self.tick += 1
        self.steady_ticks += int(steady)
        q = np.array(self.joints.qpos).ravel()
        lo, hi = self.ranges[:, 0], self.ranges[:, 1]
        if np.any((q <= lo + LIMIT_MARGIN) | (q >= hi - LIMIT_MARGIN)):
            self.events["joint_limit"] += 1
        tau = np.array(self.act.ctrl).ravel()
        if steady and np.any(np.abs(tau) >= self.limit - 1e-9):
            self.events["torque_limit"] += 1
        if self.tau_prev is not None:
            self.chatter.append(float(np.mean(np.abs(tau - self.tau_prev) / self.limit)))
        self.tau_prev = tau
        tx, ty, _, _, swing = self.planner.toe_targets(t, self.x0, self.y0, self.a)
        q_hip, q_arm, _ = kinematics.inverse(tx, ty)
        q_des = np.empty(8)
        q_des[0::2], q_des[1::2] = q_hip, q_arm
        self.sq_err.append(float(np.mean((q - q_des) ** 2)))
        if steady and np.any(swing):
            n = physics.data.ncon
            touching = set(physics.data.contact.geom1[:n]) | set(physics.data.contact.geom2[:n])
            middle = self._mid_swing(t)
            self.events["swing_contact"] += int(any(middle[leg] and gid in touching
                                                    for leg, gid in enumerate(self.toe_order)))

    def _mid_swing(self, t) -> np.ndarray:
        """Per leg: whether time t lies in the middle `SWING_MIDDLE` of that leg's swing (in swing both
        SWING_MIDDLE[0] T_sw before and after)."""
        dt = SWING_MIDDLE[0] * self.planner.T_sw
        before = self.planner.toe_targets(t - dt, self.x0, self.y0, self.a)[4]
        after = self.planner.toe_targets(t + dt, self.x0, self.y0, self.a)[4]
        return np.asarray(before) & np.asarray(after)

    def result(self) -> Dict:
        n = len(self.chatter)
        thirds = [np.mean(self.chatter[i * n // 3:(i + 1) * n // 3]) for i in range(3)] if n >= 3 else [0, 0, 0]
        growing = bool(thirds[1] > 0 and thirds[2] > GROWTH * thirds[1])
        self.events["growing_oscillation"] = int(growing)
        self.events["fall"] = int(bool(self.task.metrics["fallen"]))
        ticks = max(1, self.steady_ticks)
        return {"fall": self.events["fall"], "joint_limit": int(self.events["joint_limit"] > 0),
                "growing_oscillation": self.events["growing_oscillation"],
                "torque_limit_share": self.events["torque_limit"] / ticks,
                "swing_contact_share": self.events["swing_contact"] / ticks, "chatter_thirds": [float(c) for c in thirds],
                "rms_tracking_error": float(np.sqrt(np.mean(self.sq_err))) if self.sq_err else None,
                "cost_of_transport": _finite(self.task.metrics["cost_of_transport"]),
                "distance": float(self.task.metrics["distance"])}


def _finite(value):
    value = float(value)
    return value if np.isfinite(value) and value >= 0 else None


def run(gains: Sequence[float], gait: np.ndarray, seed: int, seconds: float) -> Dict:
    """One run: the constant `gait` on trot_energy with the PV gains (Kp_hip, Kv_hip, Kp_knee, Kv_knee) as the
    task's kp, kv (any positive values: the sweep reaches past the learnable gain box)."""
    env = suite.load("laelaps", "trot_energy", task_kwargs={
        "random": int(seed), "time_limit": float(seconds), "goal_distance": 1000.0,
        "kp": [float(gains[0]), float(gains[2])], "kv": [float(gains[1]), float(gains[3])]})
    ts = env.reset()  # first: a reset may compile a new physics, and the observer binds to this one
    observer = Observer(env, gait)
    env.add_tick_callback(observer)
    while not ts.last():
        ts = env.step(gait)
    return {"gains": [float(g) for g in gains], "seed": int(seed), **observer.result()}


def failed(r: Dict, baseline: Dict) -> List[str]:
    """The events of run `r`: the absolute ones, and the shares above the default gains' run `baseline`."""
    out = [e for e in ("fall", "joint_limit", "growing_oscillation") if r[e]]
    for e in ("torque_limit", "swing_contact"):
        if r[f"{e}_share"] > baseline[f"{e}_share"] + RATE_MARGIN:
            out.append(e)
    return out


def baselines(seeds, seconds: float, gait_set) -> Dict:
    """The default gains' run of every (gait, seed)."""
    return {(g, s): run(DEFAULT, gait, s, seconds) for g, gait in gait_set.items() for s in seeds}


def _failed(r: Dict, base: Dict) -> List[str]:
    return failed(r, base[(r["gait"], r["seed"])])


def sweep_one_at_a_time(points: int, seeds, seconds: float, gait_set, factors=None) -> List[Dict]:
    """Each gain over `points` log-spaced values (`factors` (low, high) of its default; default WIDE_LOWER..UPPER),
    the default included, the others at their defaults."""
    rows = []
    for i, name in enumerate(GAIN_NAMES):
        low, high = (WIDE_LOWER[i], WIDE_UPPER[i]) if factors is None else (factors[0] * DEFAULT[i],
                                                                             factors[1] * DEFAULT[i])
        for value in sorted(set(np.geomspace(low, high, points).tolist()) | {DEFAULT[i]}):
            gains = DEFAULT.copy()
            gains[i] = value
            for gait_name, gait in gait_set.items():
                for seed in seeds:
                    rows.append({"sweep": "one_at_a_time", "gain": name, "value": float(value), "gait": gait_name,
                                 **run(gains, gait, seed, seconds)})
    return rows


def edges(rows: List[Dict], base: Dict) -> Dict[str, Dict]:
    """Per gain: the last swept value on each side of the default with no event in any run, and what failed beyond."""
    out = {}
    for i, name in enumerate(GAIN_NAMES):
        mine = [r for r in rows if r["gain"] == name]
        values = sorted({r["value"] for r in mine})
        clean = {v: not any(_failed(r, base) for r in mine if r["value"] == v) for v in values}
        lower = upper = None
        for v in sorted([v for v in values if v <= DEFAULT[i]], reverse=True):
            if not clean[v]:
                break
            lower = v
        for v in [v for v in values if v >= DEFAULT[i]]:
            if not clean[v]:
                break
            upper = v
        beyond = sorted({e for r in mine for e in _failed(r, base) if (lower is None or r["value"] < lower)
                         or (upper is None or r["value"] > upper)})
        out[name] = {"lower": lower, "upper": upper, "events_beyond": beyond,
                     "current_box": [float(GAIN_LOWER[i]), float(GAIN_UPPER[i])]}
    return out


def corners(box: Dict[str, Dict], seeds, seconds: float, gait_set) -> List[Dict]:
    rows = []
    sides = [(box[n]["lower"], box[n]["upper"]) for n in GAIN_NAMES]
    if any(v is None for side in sides for v in side):
        return rows
    for corner in itertools.product(*sides):
        for gait_name, gait in gait_set.items():
            for seed in seeds:
                rows.append({"sweep": "corner", "gait": gait_name, **run(np.array(corner), gait, seed, seconds)})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--points", type=int, default=9, help="values per gain in the one-at-a-time sweep")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--seconds", type=float, default=10.0, help="episode length [s]")
    parser.add_argument("--factors", default=None, help="LOW,HIGH: sweep each gain from LOW to HIGH times its "
                        "default (default: WIDE_LOWER to WIDE_UPPER, about a decade either side)")
    parser.add_argument("--output", required=True)
    args = parser.parse_args(argv)
    if args.points < 3 or not args.seconds > 0:
        parser.error("--points must be >= 3 and --seconds > 0")
    seeds = [int(s) for s in args.seeds.split(",")]
    factors = None
    if args.factors:
        try:
            factors = tuple(float(v) for v in args.factors.split(","))
        except ValueError:
            factors = ()
        if len(factors) != 2 or not 0 < factors[0] < 1 < factors[1]:
            parser.error(f"--factors={args.factors!r} must be LOW,HIGH with 0 < LOW < 1 < HIGH")
    t0 = time.time()
    gait_set = gaits()
    base = baselines(seeds, args.seconds, gait_set)
    rows = sweep_one_at_a_time(args.points, seeds, args.seconds, gait_set, factors)
    box = edges(rows, base)
    corner_rows = corners(box, seeds, args.seconds, gait_set)
    corner_events = sorted({e for r in corner_rows for e in _failed(r, base)})
    report = {"command": "python benchmarks/gain_box.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "seconds_per_run": args.seconds, "seeds": seeds, "gaits": {k: v.tolist() for k, v in gait_set.items()},
              "default": DEFAULT.tolist(), "edges": box, "corners_hold": bool(corner_rows) and not corner_events,
              "corner_events": corner_events, "rate_margin": RATE_MARGIN,
              "baselines": [{"gait": g, **r} for (g, _), r in base.items()], "runs": rows + corner_rows, "wall_clock_s": round(time.time() - t0, 1)}
    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    with open(args.output + ".tmp", "w") as f:
        json.dump(report, f, indent=1, allow_nan=False)
    os.replace(args.output + ".tmp", args.output)
    print("| gain | default | current box | derived lower | derived upper | events beyond |")
    print("|---|---|---|---|---|---|")
    for i, name in enumerate(GAIN_NAMES):
        e = box[name]
        fmt = lambda v: "none clean" if v is None else f"{v:.4g}"  # noqa: E731
        print(f"| {name} | {DEFAULT[i]:g} | {e['current_box'][0]:g}-{e['current_box'][1]:g} | {fmt(e['lower'])} | "
              f"{fmt(e['upper'])} | {', '.join(e['events_beyond']) or '-'} |")
    print(f"corners: {len(corner_rows)} runs, " + ("no event" if report["corners_hold"] else
                                                   f"events {corner_events}"))
    print(f"wrote {args.output} ({report['wall_clock_s']} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
