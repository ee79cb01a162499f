"""What the motors do under a policy: the PV gains over an episode, the toe tracking error the policy accepts, and the
peak torques against the actuators' limits, so a reader can judge whether the real Laelaps II could run it.

    python -m laelaps_dmc.actuation --task trot_energy_gains --policy agents/tuned_gait_gains/gait_action.json \
        --output_dir agents/tuned_gait_gains
    python -m laelaps_dmc.actuation --task trot_energy --policy constant:agents/tuned_gait/gait.json --episodes 3

Each episode (seeds `--seed`, `--seed` + 1, ...; the evaluation seeds 100-109 by default) runs to its end with an
observer after every 2 ms control tick (`LaelapsEnvironment.add_tick_callback`; it reads the physics and changes
nothing). Per tick it records:

  * the PV gains in use (`TrotController.kp`, `kv`, per actuator: on `trot_energy_gains` the policy's, with any
    domain randomisation applied);
  * the PV torque of each actuator [N m] against its saturation `torque_limit` (paper section 2.2: 70.21 N m at
    the hips, 109.76 N m at the knees; the law clips there);
  * the toe tracking error [m]: the distance in the leg plane between the toe the PV loop is commanded to (forward
    kinematics of the tick's joint targets) and the toe of the measured joint angles, per leg;
  * the actuated joints' distance to the ends of their ranges [rad].

Per episode: the peak |torque| as a fraction of the limit and the share of ticks at the limit, hips and knees apart;
the toe error's RMS, 95th percentile and maximum; the ticks within `LIMIT_MARGIN` of a joint range's end; the range
of each gain; and the episode's outcome (goal, fall, CoT). The report gives each as the mean over the episodes with
its 95 % bootstrap interval (`laelaps_dmc.statistics`), and `actuation.png` plots the first episode.

Writes `actuation.json`, `actuation.md` and `actuation.png` to `--output_dir` (or prints the table only).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import json  # noqa: E402
import shlex  # noqa: E402
from typing import Dict, List, Optional  # noqa: E402

import numpy as np  # noqa: E402
from absl import flags  # noqa: E402

from laelaps_dmc import statistics  # noqa: E402
from laelaps_dmc.control import kinematics  # noqa: E402
from laelaps_dmc.control.legs import ACTUATOR_JOINT_TYPES, LEGS  # noqa: E402

#: Distance to a joint range's end [rad] that counts as hitting the limit (the gain-box benchmark's).
LIMIT_MARGIN = 1e-3
HIPS = np.array([t == "hip" for t in ACTUATOR_JOINT_TYPES])
#: The gains of the report, in trot_energy_gains' action order (`controller.GAIN_NAMES`).
GAINS = ("kp_hip", "kv_hip", "kp_knee", "kv_knee")
#: The per-episode numbers the report gives with an interval: key -> (label, unit).
SUMMARY_KEYS = {
    "peak_torque_fraction_hip": ("peak |torque| of the hips / limit", "1"),
    "peak_torque_fraction_knee": ("peak |torque| of the knees / limit", "1"),
    "saturated_share_hip": ("ticks with a hip at its torque limit", "share"),
    "saturated_share_knee": ("ticks with a knee at its torque limit", "share"),
    "peak_torque_fraction_hip_steady": ("peak |torque| of the hips / limit, after the first gait cycle", "1"),
    "peak_torque_fraction_knee_steady": ("peak |torque| of the knees / limit, after the first gait cycle", "1"),
    "saturated_share_hip_steady": ("ticks with a hip at its limit, after the first gait cycle", "share"),
    "saturated_share_knee_steady": ("ticks with a knee at its limit, after the first gait cycle", "share"),
    "saturated_share_hip_steady_off_liftoff": ("ticks with a hip at its limit, after the first gait cycle, other than "
                                               "its leg's liftoff tick", "share"),
    "torque_limit_share": ("ticks with any motor at its limit, after the first gait cycle (the task's metric)",
                           "share"),
    "toe_error_rms": ("toe tracking error, RMS", "mm"),
    "toe_error_p95": ("toe tracking error, 95th percentile", "mm"),
    "toe_error_max": ("toe tracking error, max", "mm"),
    "toe_error_max_steady": ("toe tracking error, max after the first gait cycle", "mm"),
    "joint_limit_ticks": ("ticks with a joint within 1 mrad of its range's end", "ticks"),
    "min_joint_limit_margin": ("closest approach to a joint range's end", "rad"),
    **{f"{g}_{stat}": (f"{g} {stat}", "N m/rad" if g.startswith("kp") else "N m s/rad")
       for g in GAINS for stat in ("min", "max")},
    "cost_of_transport": ("CoT", "1"),
    "success": ("reached the goal", "share"),
    "fallen": ("fell", "share"),
}


class ActuationObserver:
    """Tick callback that records the gains, torques, tracking and joint-limit margins of one episode.

    Args:
      env: a `LaelapsEnvironment` of a Trot task, after its reset (the observer binds to that physics).
    """

    def __init__(self, env):
        task = env.task
        self._task = task
        joints = env.physics.bind(task.robot.actuated_joints)
        self._joints = joints
        self._range = np.array(joints.range)
        self._actuators = env.physics.bind(task.robot.actuators)
        self.torque_limit = np.asarray(task.controller.torque_limit, float)
        self.pv_timestep = float(task.pv_timestep)
        # The standing start's first gait cycle (T_step, eq. 3) is reported apart: its settling saturates the motors
        # at any gains. The task's own boundary, so this report and `torque_limit_share` count the same ticks.
        self.steady_tick = int(task.config.steady_tick)
        self.rows: Dict[str, List[np.ndarray]] = {k: [] for k in ("tau", "kp", "kv", "toe_error", "limit_margin",
                                                                  "liftoff")}
        self._planner = task.planner

    def __call__(self, physics):
        q = np.array(self._joints.qpos, float).ravel()
        q_des, _ = self._task.tick_targets
        # Actuator order is (hip, knee) per leg: hip angle and knee-arm angle of the IK (kinematics.inverse).
        x, y = kinematics.forward(q[0::2], q[1::2])
        x_des, y_des = kinematics.forward(q_des[0::2], q_des[1::2])
        self.rows["toe_error"].append(np.hypot(x - x_des, y - y_des))
        self.rows["tau"].append(np.array(self._actuators.ctrl, float).ravel())
        kp, kv = self._task.tick_gains  # the ramped ones while a new action takes over (action_blend)
        self.rows["kp"].append(kp)
        self.rows["kv"].append(kv)
        self.rows["limit_margin"].append(np.minimum(q - self._range[:, 0], self._range[:, 1] - q))
        # The tick's planner time is the tick count before it; t_traj = 0 is a leg's first swing tick (eq. 3), where
        # eq. (5)'s stance velocity -V_st steps to eq. (4)'s swing start at rest.
        t = (len(self.rows["tau"]) - 1) * self.pv_timestep
        self.rows["liftoff"].append(self._planner.t_traj(t) < 0.5 * self.pv_timestep)

    def arrays(self) -> Dict[str, np.ndarray]:
        """(n_ticks, 8) per quantity (toe_error: (n_ticks, 4) in LEGS order), the tick times `t` [s] and `steady`
        (the ticks after the first gait cycle, `TaskConfig.steady_tick` on)."""
        out = {k: np.array(v, float) for k, v in self.rows.items()}
        ticks = np.arange(len(self.rows["tau"]))
        out["t"] = (ticks + 1) * self.pv_timestep
        out["steady"] = ticks >= self.steady_tick
        return out


def episode_summary(arrays: Dict[str, np.ndarray], torque_limit: np.ndarray, record: Dict) -> Dict:
    """The per-episode numbers of `SUMMARY_KEYS` from an observer's `arrays` and the episode record."""
    tau, toe = arrays["tau"], arrays["toe_error"]
    if len(tau) == 0:
        raise ValueError("the episode ran no control tick")
    fraction = np.abs(tau) / torque_limit
    at_limit = np.abs(tau) >= torque_limit - 1e-9
    steady = np.asarray(arrays["steady"], bool)
    out = {}
    for joint, mask in (("hip", HIPS), ("knee", ~HIPS)):
        out[f"peak_torque_fraction_{joint}"] = float(fraction[:, mask].max())
        out[f"saturated_share_{joint}"] = float(at_limit[:, mask].any(axis=1).mean())
        # None when the episode ended (a fall) within its first gait cycle.
        out[f"peak_torque_fraction_{joint}_steady"] = float(fraction[steady][:, mask].max()) if steady.any() else None
        out[f"saturated_share_{joint}_steady"] = (float(at_limit[steady][:, mask].any(axis=1).mean())
                                                  if steady.any() else None)
    # What the planner's liftoff velocity step does not explain (BUILD_NOTES, "Where the hips hit their limit").
    liftoff = np.asarray(arrays["liftoff"], bool)[:, np.flatnonzero(HIPS) // 2]  # each hip's own leg
    off_liftoff = (at_limit[:, HIPS] & ~liftoff)[steady]
    out["saturated_share_hip_steady_off_liftoff"] = float(off_liftoff.any(axis=1).mean()) if steady.any() else None
    out["torque_limit_share"] = record.get("torque_limit_share")  # what --keep_best_no_torque_limit reads
    out["toe_error_rms"] = float(1e3 * np.sqrt(np.mean(toe ** 2)))
    out["toe_error_p95"] = float(1e3 * np.quantile(toe, 0.95))
    out["toe_error_max"] = float(1e3 * toe.max())
    out["toe_error_max_steady"] = float(1e3 * toe[steady].max()) if steady.any() else None
    out["toe_error_rms_per_leg"] = {leg: float(1e3 * np.sqrt(np.mean(toe[:, i] ** 2))) for i, leg in enumerate(LEGS)}
    out["joint_limit_ticks"] = int((arrays["limit_margin"] <= LIMIT_MARGIN).any(axis=1).sum())
    out["min_joint_limit_margin"] = float(arrays["limit_margin"].min())
    for name, values in (("kp_hip", arrays["kp"][:, HIPS]), ("kv_hip", arrays["kv"][:, HIPS]),
                         ("kp_knee", arrays["kp"][:, ~HIPS]), ("kv_knee", arrays["kv"][:, ~HIPS])):
        out[f"{name}_min"], out[f"{name}_max"] = float(values.min()), float(values.max())
    cot = record.get("cost_of_transport")
    out["cost_of_transport"] = float(cot) if cot is not None and np.isfinite(cot) else None
    out["success"] = float(bool(record.get("success")))
    out["fallen"] = float(bool(record.get("fallen")))
    out["peak_torque_nm"] = {f"{LEGS[i // 2]}_{ACTUATOR_JOINT_TYPES[i]}": float(np.abs(tau[:, i]).max())
                             for i in range(tau.shape[1])}
    return out


def run_episode(task: str, policy_spec, seed: int, task_kwargs: Optional[dict] = None):
    """One episode to its end: (summary, arrays, torque_limit)."""
    from laelaps_dmc import suite
    from laelaps_dmc.env import metrics
    from laelaps_dmc.learning import policy as policy_lib
    env = suite.load("laelaps", task, task_kwargs={"random": int(seed), **(task_kwargs or {})})
    policy = policy_lib.make_policy(policy_spec, env, seed=int(seed))
    ts = env.reset()  # first: the observer binds to the physics of this episode
    observer = ActuationObserver(env)
    env.add_tick_callback(observer)
    episode_return, steps = 0.0, 0
    while not ts.last():
        ts = env.step(policy(ts.observation))
        episode_return += float(ts.reward)
        steps += 1
    record = metrics.episode_record(env.task.metrics, episode_return, steps)
    arrays = observer.arrays()
    summary = {"seed": int(seed), **episode_summary(arrays, observer.torque_limit, record)}
    return summary, arrays, observer.torque_limit


def summarise(episodes: List[Dict], resamples: int = statistics.DEFAULT_RESAMPLES) -> Dict[str, Dict]:
    """Mean and 95 % bootstrap interval of every `SUMMARY_KEYS` number over the episodes (None where undefined)."""
    return {k: statistics.mean_interval([e[k] for e in episodes], resamples=resamples) for k in SUMMARY_KEYS}


def markdown_table(summary: Dict[str, Dict], torque_limit: np.ndarray) -> str:
    lines = ["| quantity | mean [95 % interval] | unit |", "|---|---|---|"]
    for key, (label, unit) in SUMMARY_KEYS.items():
        s = summary[key]
        if unit == "share":  # to 0.1 %: a saturation share of a few ticks in a thousand still shows
            s = {**s, **{k: None if s[k] is None else 100 * s[k] for k in ("mean", "low", "high")}}
            lines.append(f"| {label} | {statistics.format_interval(s, 1)} | % |")
            continue
        digits = 3 if unit in ("1", "rad") else (1 if unit in ("mm", "ticks") else 0)
        lines.append(f"| {label} | {statistics.format_interval(s, digits)} | {unit} |")
    hip, knee = torque_limit[HIPS][0], torque_limit[~HIPS][0]
    lines.append(f"\nTorque limits (paper section 2.2): hips {hip:.2f} N m, knees {knee:.2f} N m.")
    return "\n".join(lines)


def plot(arrays: Dict[str, np.ndarray], torque_limit: np.ndarray, path: str, title: str) -> None:
    """The first episode: the gains (of the RF leg), the RF torques against the limits, and every toe's error."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = arrays["t"]
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    ax = axes[0]
    ax.plot(t, arrays["kp"][:, 0], label="Kp hip")
    ax.plot(t, arrays["kp"][:, 1], label="Kp knee")
    ax.set_ylabel("Kp [N m/rad]")
    ax.legend(loc="upper right")
    ax = axes[1]
    ax.plot(t, arrays["kv"][:, 0], label="Kv hip")
    ax.plot(t, arrays["kv"][:, 1], label="Kv knee")
    ax.set_ylabel("Kv [N m s/rad]")
    ax.legend(loc="upper right")
    ax = axes[2]
    for i, name in ((0, "RF hip"), (1, "RF knee")):
        line, = ax.plot(t, arrays["tau"][:, i], lw=0.6, label=name)
        for sign in (1, -1):
            ax.axhline(sign * torque_limit[i], color=line.get_color(), ls="--", lw=0.8)
    ax.set_ylabel("torque [N m]\n(dashed: limits)")
    ax.legend(loc="upper right")
    ax = axes[3]
    for i, leg in enumerate(LEGS):
        ax.plot(t, 1e3 * arrays["toe_error"][:, i], lw=0.6, label=leg)
    ax.set_ylabel("toe tracking error [mm]")
    ax.set_xlabel("t [s]")
    ax.legend(loc="upper right", ncol=4)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------------------------- CLI


def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    flags.DEFINE_string("task", "trot_energy_gains", "task name (laelaps_dmc.suite)", flag_values=fv)
    flags.DEFINE_string("policy", "nominal", "one policy: nominal, constant:PATH.json, a policy.pt or .onnx",
                        flag_values=fv)
    flags.DEFINE_integer("episodes", 10, "seeded episodes (seed, seed + 1, ...)", flag_values=fv)
    flags.DEFINE_integer("seed", 100, "seed of the first episode", flag_values=fv)
    flags.DEFINE_string("task_kwargs", "{}", "JSON object of task arguments", flag_values=fv)
    flags.DEFINE_string("output_dir", None, "write actuation.json, actuation.md and actuation.png here",
                        flag_values=fv)


def run(f) -> int:
    from laelaps_dmc import cli, suite
    from laelaps_dmc.learning import policy as policy_lib
    tasks = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
    cli.check(f.task in tasks, "task", f.task, f"one of {list(tasks)}")
    cli.check(f.episodes >= 1, "episodes", f.episodes, "an integer >= 1")
    cli.check(f.seed >= 0, "seed", f.seed, "an integer >= 0")
    cli.check(f.output_dir is None or not os.path.isfile(f.output_dir), "output_dir", f.output_dir,
              "a directory (this is a file)")
    task_kwargs = cli.json_dict("task_kwargs", f.task_kwargs)
    env = suite.load("laelaps", f.task, task_kwargs=task_kwargs)
    spec = env.action_spec()
    try:
        policy_lib.check_policy_spec(f.policy, spec.minimum, spec.maximum)
    except (ValueError, FileNotFoundError) as e:
        raise cli.FlagError(f"--policy {f.policy!r}: {e}") from None
    episodes, first, limit = [], None, None
    for seed in range(f.seed, f.seed + f.episodes):
        summary, arrays, limit = run_episode(f.task, f.policy, seed, task_kwargs)
        episodes.append(summary)
        first = arrays if first is None else first
    summary = summarise(episodes)
    table = markdown_table(summary, limit)
    print(table)
    if f.output_dir:
        os.makedirs(f.output_dir, exist_ok=True)
        given = sorted({f[name].name for name in f if f[name].present})
        command = " ".join(["python -m laelaps_dmc.actuation"] + [shlex.quote(f[n].serialize()) for n in given])
        report = {"task": f.task, "policy": f.policy, "task_kwargs": task_kwargs, "command": command,
                  "torque_limit_nm": limit.tolist(), "summary": summary, "episodes": episodes}
        with open(os.path.join(f.output_dir, "actuation.json"), "w") as fh:
            json.dump(report, fh, indent=1, allow_nan=False)
            fh.write("\n")
        with open(os.path.join(f.output_dir, "actuation.md"), "w") as fh:
            fh.write(f"# Actuation of {f.policy} on {f.task}\n\n{f.episodes} episodes, seeds {f.seed}-"
                     f"{f.seed + f.episodes - 1}, 5 kHz physics, 500 Hz PV law.\n\n```bash\n{command}\n```\n\n"
                     f"{table}\n\n![the first episode](actuation.png)\n")
        plot(first, limit, os.path.join(f.output_dir, "actuation.png"), f"{f.policy} on {f.task}, seed {f.seed}")
        print(f"wrote {f.output_dir}/actuation.json, actuation.md, actuation.png")
    return 0


if __name__ == "__main__":
    from laelaps_dmc import cli as _cli
    _cli.run_tool(define_flags, run)
