"""Contact-pattern analysis: which toes touch the ground, sampled at the 500 Hz control ticks, and how trot-like it is.

    python -m laelaps_dmc.gait --policy nominal
    python -m laelaps_dmc.gait --policy nominal,constant:agents/tuned_gait/gait.json --seeds 0,1,2

A toe is *in contact* when any MuJoCo contact involves the toe geom (`robot.toes`) and a ground geom
(`arena.ground_geoms`). In a trot (paper section 3.2: the diagonal pairs RF+LH and LF+RH have the same phase and
are T_step / 2 apart) the two legs of each diagonal pair touch down and lift off together. Measures, over a window
of samples:

  * `pair_agreement`       - per diagonal pair {"RF+LH", "LF+RH"}, the fraction of samples at which its two toes
    have the same contact state (both down or both up);
  * `diagonal_agreement`   - the smaller of the two: the fraction that *each* pair reaches (the trot criterion);
  * `both_pairs_agreement` - the fraction of samples at which both pairs agree at the same time (stricter: a
    touchdown offset in either pair counts against it);
  * `lateral_support`      - the fraction of samples with both left or both right toes down and neither diagonal
    pair's two toes both down: a pace-like support, which a trot does not have;
  * `duty_factor`          - per leg, the fraction of samples in contact.

The default window is t in (1, 5] s: 4 s (2000 samples) after the first 1 s gait cycle (T_step = T_sw + T_st), so
the settling from the standing start is not counted. Samples are taken after every control tick
(`LaelapsEnvironment.add_tick_callback`).
"""

from __future__ import annotations

import os
from typing import Dict, Optional

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from absl import flags  # noqa: E402

from laelaps_dmc.env.robot import LEGS  # noqa: E402

#: The diagonal pairs of the trot, as indices into LEGS (RF, RH, LF, LH).
DIAGONAL_PAIRS = {"RF+LH": (LEGS.index("RF"), LEGS.index("LH")), "LF+RH": (LEGS.index("LF"), LEGS.index("RH"))}
#: The same-side pairs (a pace or a lateral sequence puts both on the ground together).
LATERAL_PAIRS = {"RF+RH": (LEGS.index("RF"), LEGS.index("RH")), "LF+LH": (LEGS.index("LF"), LEGS.index("LH"))}


class ContactSampler:
    """Tick callback that records which toes touch the ground after every control tick.

    Args:
      env: a `LaelapsEnvironment` with a Trot task; the sampler reads `env.task.robot.toes` and
        `env.task.arena.ground_geoms`.
    """

    def __init__(self, env):
        physics = env.physics
        self._toe_ids = np.asarray(physics.bind(env.task.robot.toes).element_id).ravel()
        self._ground_ids = np.asarray(physics.bind(env.task.arena.ground_geoms).element_id).ravel()
        self.times = []
        self.states = []

    def contacts(self, physics) -> np.ndarray:
        """(4,) bool in LEGS order: toe i touches a ground geom now."""
        n = physics.data.ncon
        state = np.zeros(len(self._toe_ids), bool)
        if n:
            pairs = physics.data.contact.geom[:n]
            ground = np.isin(pairs, self._ground_ids)
            for i, toe in enumerate(self._toe_ids):
                state[i] = bool(np.any((pairs[:, 0] == toe) & ground[:, 1] | (pairs[:, 1] == toe) & ground[:, 0]))
        return state

    def __call__(self, physics):
        self.times.append(float(physics.time()))
        self.states.append(self.contacts(physics))

    @property
    def array(self) -> np.ndarray:
        """(n_samples, 4) bool contact states, one row per control tick."""
        return np.array(self.states, bool).reshape(-1, len(self._toe_ids))


#: The analysed window (start, end] [s]: 4 s after the first 1 s gait cycle.
DEFAULT_WINDOW = (1.0, 5.0)


def record_contacts(env, policy, seconds: Optional[float] = DEFAULT_WINDOW[1]):
    """Runs `policy` from `env.reset()` for `seconds` [s] (None: to the episode's end) and samples the toe contacts.

    Returns:
      (times [s] (n,), contacts (n, 4) bool in LEGS order, episode record or None): the record
      (`metrics.episode_record`) when the episode ended, by a fall, the goal or the time limit.
    """
    from laelaps_dmc.env import metrics
    if seconds is not None and not (np.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds={seconds!r} must be a finite duration > 0 s (or None: to the episode's end)")
    timestep = env.reset()
    sampler = ContactSampler(env)
    env.add_tick_callback(sampler)
    max_steps = np.inf if seconds is None else int(np.ceil(seconds / env.task.control_timestep - 1e-9))
    steps, episode_return, record = 0, 0.0, None
    try:
        while steps < max_steps:
            timestep = env.step(policy(timestep.observation))
            steps += 1
            episode_return += float(timestep.reward)
            if timestep.last():
                record = metrics.episode_record(env.task.metrics, episode_return, steps)
                break
    finally:
        env.remove_tick_callback(sampler)
    times = np.array(sampler.times)
    keep = times <= (np.inf if seconds is None else seconds + 1e-9)
    return times[keep], sampler.array[keep], record


def contact_pattern(contacts: np.ndarray) -> Dict:
    """The trot measures of the module docstring from (n, 4) bool contact samples in LEGS order."""
    c = np.asarray(contacts, bool)
    if c.ndim != 2 or c.shape[1] != len(LEGS) or len(c) == 0:
        raise ValueError(f"contacts has shape {c.shape}; expected (n_samples >= 1, {len(LEGS)})")
    same = {name: c[:, i] == c[:, j] for name, (i, j) in DIAGONAL_PAIRS.items()}
    both_down = lambda pairs: np.any([c[:, i] & c[:, j] for i, j in pairs.values()], axis=0)
    lateral = both_down(LATERAL_PAIRS) & ~both_down(DIAGONAL_PAIRS)
    pairs = {name: float(np.mean(s)) for name, s in same.items()}
    return {
        "samples": int(len(c)),
        "diagonal_agreement": min(pairs.values()),
        "pair_agreement": pairs,
        "both_pairs_agreement": float(np.mean(np.logical_and.reduce(list(same.values())))),
        "lateral_support": float(np.mean(lateral)),
        "duty_factor": {leg: float(np.mean(c[:, i])) for i, leg in enumerate(LEGS)},
    }


def analyse(task: str = "trot_energy", policy_spec="nominal", seed: int = 0, window=DEFAULT_WINDOW,
            to_end: bool = False, task_kwargs: Optional[dict] = None) -> Dict:
    """Contact pattern of `policy_spec` (see `policy.make_policy`) in the window (start, end] [s] of episode `seed`.

    `to_end` runs the episode on to its end and adds its record under "episode" (distance, CoT, success, ...).
    Raises ValueError if the episode ends (a fall) before the window does.
    """
    from laelaps_dmc.learning import policy as policy_lib
    from laelaps_dmc import suite
    start, end = (float(w) for w in window)
    if not (0 <= start < end and np.isfinite(end)):
        raise ValueError(f"window={tuple(window)!r} must be (start, end) [s] with 0 <= start < end")
    env = suite.load("laelaps", task, task_kwargs={"random": seed, **(task_kwargs or {})})
    policy = policy_lib.make_policy(policy_spec, env, seed=seed)
    times, contacts, record = record_contacts(env, policy, None if to_end else end)
    if len(times) == 0 or times[-1] < end - 1e-9:
        raise ValueError(f"{policy_spec} on {task}, seed {seed}: the episode ended at t = "
                         f"{times[-1] if len(times) else 0:.2f} s, before the window ({start}, {end}] s")
    keep = (times > start + 1e-9) & (times <= end + 1e-9)
    result = {"task": task, "policy": str(policy_spec), "seed": seed, "window": [start, end],
              **contact_pattern(contacts[keep])}
    if to_end:
        result["episode"] = record
    return result


def format_pattern(result: Dict) -> str:
    pairs = ", ".join(f"{k} {v:.1%}" for k, v in result["pair_agreement"].items())
    duty = ", ".join(f"{k} {v:.2f}" for k, v in result["duty_factor"].items())
    start, end = result["window"]
    return (f"{result['policy']} on {result['task']}, seed {result['seed']}, {result['samples']} samples in "
            f"t = ({start:g}, {end:g}] s:\n"
            f"  each diagonal pair shares contact state >= {result['diagonal_agreement']:.1%} ({pairs}); "
            f"both at once {result['both_pairs_agreement']:.1%}\n"
            f"  lateral-only support: {result['lateral_support']:.1%}; duty factor: {duty}" + _format_episode(result))


def _format_episode(result: Dict) -> str:
    ep = result.get("episode")
    if not ep:
        return ""
    cot = "undefined" if ep["cost_of_transport"] is None else f"{ep['cost_of_transport']:.3f}"
    end = "reached the goal" if ep["success"] else ("fell" if ep["fallen"] else "time limit")
    return (f"\n  episode: {end} after {ep['steps']} steps, distance {ep['distance']:.2f} m, CoT {cot}, "
            f"speed {ep['speed']:.3f} m/s, max |yaw| {ep['max_abs_yaw']:.3f} rad")


def format_summary(results) -> str:
    """One line over several seeds of one policy: the worst diagonal agreement and the episodes' outcomes."""
    agree = [r["diagonal_agreement"] for r in results]
    line = (f"{results[0]['policy']}: {len(results)} seeds, diagonal agreement min {min(agree):.1%}, "
            f"mean {np.mean(agree):.1%}")
    episodes = [r["episode"] for r in results if r.get("episode")]
    if episodes:
        cots = [e["cost_of_transport"] for e in episodes if e["cost_of_transport"] is not None]
        line += (f"; reached the goal in {sum(e['success'] for e in episodes)}/{len(episodes)}, "
                 f"mean CoT {np.mean(cots):.3f} over {len(cots)} episodes" if cots else "")
    return line


# --------------------------------------------------------------------------------------------------------- CLI


def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    flags.DEFINE_string("task", "trot_energy", "task name (laelaps_dmc.suite)", flag_values=fv)
    flags.DEFINE_list("policy", ["nominal"], "policies: nominal, random, constant:PATH.json or policy.pt paths",
                      flag_values=fv)
    flags.DEFINE_list("seeds", ["0"], "episode seeds (comma-separated)", flag_values=fv)
    flags.DEFINE_list("window", [str(w) for w in DEFAULT_WINDOW], "analysed window start,end [s] of simulated time",
                      flag_values=fv)
    flags.DEFINE_boolean("to_end", False, "run each episode to its end and report its outcome (success, CoT)",
                         flag_values=fv)


def run(f) -> int:
    from laelaps_dmc import cli, suite
    from laelaps_dmc.learning import policy as policy_lib
    tasks = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
    cli.check(f.task in tasks, "task", f.task, f"one of {list(tasks)}")
    try:
        window = [float(w) for w in f.window]
    except ValueError:
        window = []
    cli.check(len(window) == 2 and 0 <= window[0] < window[1] and np.isfinite(window[1]), "window",
              ",".join(f.window), "start,end [s] with 0 <= start < end")
    seeds = cli.int_list("seeds", f.seeds, minimum=0)
    for spec in f.policy:
        policy_lib.check_policy_spec(spec)
    for spec in f.policy:
        results = [analyse(f.task, spec, seed, window, f.to_end) for seed in seeds]
        for result in results:
            print(format_pattern(result))
        if len(results) > 1:
            print(format_summary(results))
    return 0


if __name__ == "__main__":
    from laelaps_dmc import cli as _cli
    _cli.run_tool(define_flags, run)
