"""Contact-pattern analysis: which toes touch the ground, sampled at the 500 Hz control ticks, and how trot-like it is.

    python -m laelaps_dmc.gait --policy nominal --seconds 4
    python -m laelaps_dmc.gait --policy constant:agents/tuned_gait/gait.json --seed 3

A toe is *in contact* when any MuJoCo contact involves the toe geom (`robot.toes`) and a ground geom
(`arena.ground_geoms`). In a trot (paper section 3.2: the diagonal pairs RF+LH and LF+RH have the same phase and
are T_step / 2 apart) the two legs of each diagonal pair touch down and lift off together. The measure used here:

  * `diagonal_agreement` - the fraction of samples at which RF and LH have the same contact state AND LF and RH
    have the same contact state (both pairs synchronous at once);
  * `pair_agreement`     - the same fraction for each pair alone, {"RF+LH": ..., "LF+RH": ...};
  * `lateral_support`    - the fraction of samples with both left or both right toes down and neither diagonal
    pair's two toes both down: a pace-like support, which a trot does not have;
  * `duty_factor`        - per leg, the fraction of samples in contact.

Samples are taken after every control tick (`LaelapsEnvironment.add_tick_callback`), so `seconds` of simulation
give `seconds / pv_timestep` samples (2000 in 4 s).
"""

from __future__ import annotations

import os
from typing import Dict, Optional

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from absl import flags  # noqa: E402

from laelaps_dmc.robot import LEGS  # noqa: E402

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


def record_contacts(env, policy, seconds: float = 4.0):
    """Runs `policy` from `env.reset()` for `seconds` [s] (or until the episode ends) and samples the toe contacts.

    Returns:
      (times [s] (n,), contacts (n, 4) bool in LEGS order, ended_early).
    """
    if not (np.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds={seconds!r} must be a finite duration > 0 s")
    timestep = env.reset()
    sampler = ContactSampler(env)
    env.add_tick_callback(sampler)
    steps = int(np.ceil(seconds / env.task.control_timestep - 1e-9))
    ended_early = False
    try:
        for _ in range(steps):
            timestep = env.step(policy(timestep.observation))
            if timestep.last():
                ended_early = True
                break
    finally:
        env.remove_tick_callback(sampler)
    times = np.array(sampler.times)
    keep = times <= seconds + 1e-9
    return times[keep], sampler.array[keep], ended_early


def contact_pattern(contacts: np.ndarray) -> Dict:
    """The trot measures of the module docstring from (n, 4) bool contact samples in LEGS order."""
    c = np.asarray(contacts, bool)
    if c.ndim != 2 or c.shape[1] != len(LEGS) or len(c) == 0:
        raise ValueError(f"contacts has shape {c.shape}; expected (n_samples >= 1, {len(LEGS)})")
    same = {name: c[:, i] == c[:, j] for name, (i, j) in DIAGONAL_PAIRS.items()}
    both_down = lambda pairs: np.any([c[:, i] & c[:, j] for i, j in pairs.values()], axis=0)
    lateral = both_down(LATERAL_PAIRS) & ~both_down(DIAGONAL_PAIRS)
    return {
        "samples": int(len(c)),
        "diagonal_agreement": float(np.mean(np.logical_and.reduce(list(same.values())))),
        "pair_agreement": {name: float(np.mean(s)) for name, s in same.items()},
        "lateral_support": float(np.mean(lateral)),
        "duty_factor": {leg: float(np.mean(c[:, i])) for i, leg in enumerate(LEGS)},
    }


def analyse(task: str = "trot_energy", policy_spec="nominal", seed: int = 0, seconds: float = 4.0,
            task_kwargs: Optional[dict] = None) -> Dict:
    """Contact pattern of `policy_spec` (see `policy.make_policy`) over the first `seconds` of episode `seed`."""
    from laelaps_dmc import policy as policy_lib
    from laelaps_dmc import suite
    env = suite.load("laelaps", task, task_kwargs={"random": seed, **(task_kwargs or {})})
    policy = policy_lib.make_policy(policy_spec, env, seed=seed)
    times, contacts, ended_early = record_contacts(env, policy, seconds)
    return {"task": task, "policy": str(policy_spec), "seed": seed, "seconds": float(times[-1]) if len(times) else 0.0,
            "ended_early": ended_early, **contact_pattern(contacts)}


def format_pattern(result: Dict) -> str:
    pairs = ", ".join(f"{k} {v:.1%}" for k, v in result["pair_agreement"].items())
    duty = ", ".join(f"{k} {v:.2f}" for k, v in result["duty_factor"].items())
    return (f"{result['policy']} on {result['task']}, seed {result['seed']}, {result['samples']} samples over "
            f"{result['seconds']:.2f} s{' (episode ended early)' if result['ended_early'] else ''}:\n"
            f"  diagonal pairs share contact state: {result['diagonal_agreement']:.1%} ({pairs})\n"
            f"  lateral-only support: {result['lateral_support']:.1%}; duty factor: {duty}")


# --------------------------------------------------------------------------------------------------------- CLI


def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    flags.DEFINE_string("task", "trot_energy", "task name (laelaps_dmc.suite)", flag_values=fv)
    flags.DEFINE_list("policy", ["nominal"], "policies: nominal, random, constant:PATH.json or policy.pt paths",
                      flag_values=fv)
    flags.DEFINE_list("seeds", ["0"], "episode seeds (comma-separated)", flag_values=fv)
    flags.DEFINE_float("seconds", 4.0, "simulated seconds to sample [s]", flag_values=fv)


def run(f) -> int:
    from laelaps_dmc import cli, suite
    from laelaps_dmc import policy as policy_lib
    tasks = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
    cli.check(f.task in tasks, "task", f.task, f"one of {list(tasks)}")
    cli.check(np.isfinite(f.seconds) and f.seconds > 0, "seconds", f.seconds, "a duration > 0 s")
    seeds = cli.int_list("seeds", f.seeds, minimum=0)
    for spec in f.policy:
        policy_lib.check_policy_spec(spec)
    for spec in f.policy:
        for seed in seeds:
            print(format_pattern(analyse(f.task, spec, seed, f.seconds)))
    return 0


def main(argv):
    from laelaps_dmc import cli
    cli.no_positional_args(argv)
    return run(flags.FLAGS)


if __name__ == "__main__":
    from laelaps_dmc import cli as _cli
    define_flags()
    _cli.run(main)
