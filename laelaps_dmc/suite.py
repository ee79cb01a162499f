"""`laelaps_dmc.suite`: loads Laelaps II trotting environments, mirroring `dm_control.suite`.

    from laelaps_dmc import suite
    env = suite.load("laelaps", "trot_energy")

Tasks of the domain "laelaps" (paper section 4 compares the first four):
  * trot                  - eqs. (8) only: the "no energy term" baseline;
  * trot_energy           - the paper's reward, eq. (9) with E_tot = E_act + E_el (eqs. 6-7);
  * trot_mech_energy      - the energy term with the mechanical actuation energy E_act only ("similar approaches");
  * trot_joint_accel      - a joint-acceleration penalty in place of the energy term (the paper's refs [3], [8]);
  * treadmill_trot_energy - trot_energy on the Treadmill arena, distances relative to the belt surface.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional

from laelaps_dmc.arenas import Floor, Treadmill
from laelaps_dmc.environment import LaelapsEnvironment
from laelaps_dmc.robot import Laelaps
from laelaps_dmc.tasks import Trot

DOMAIN = "laelaps"

_TASK_ENERGY_TERMS = {
    "trot": "none",
    "trot_energy": "total",
    "trot_mech_energy": "mechanical",
    "trot_joint_accel": "joint_accel",
    "treadmill_trot_energy": "total",
}
_TREADMILL_TASKS = ("treadmill_trot_energy",)
_ARENA_KWARGS = ("belt_speed", "deck_length", "deck_width", "deck_height")
_ROBOT_KWARGS = ("drivetrain", "ankle_preload", "total_mass")

#: (domain, task) pairs, as in dm_control.suite.
ALL_TASKS = tuple((DOMAIN, task) for task in _TASK_ENERGY_TERMS)
#: The tasks of the paper's comparison (level ground).
BENCHMARKING = tuple((DOMAIN, task) for task in ("trot", "trot_energy", "trot_mech_energy", "trot_joint_accel"))
TASKS_BY_DOMAIN = {DOMAIN: tuple(_TASK_ENERGY_TERMS)}


def _check_names(domain_name: str, task_name: str):
    if domain_name != DOMAIN:
        raise ValueError(f"unknown domain {domain_name!r}; valid domains: {[DOMAIN]}")
    if task_name not in _TASK_ENERGY_TERMS:
        raise ValueError(f"unknown task {task_name!r} for domain {DOMAIN!r}; valid tasks: {list(_TASK_ENERGY_TERMS)}")


def build_task(task_name: str, **task_kwargs) -> Trot:
    """The Task of `task_name`, with robot, arena and reward arguments in `task_kwargs`."""
    _check_names(DOMAIN, task_name)
    task_kwargs = dict(task_kwargs)
    if "energy_term" in task_kwargs:
        raise ValueError(f"energy_term is fixed by the task name ({task_name!r}); choose another task instead")
    arena_kwargs = {k: task_kwargs.pop(k) for k in _ARENA_KWARGS if k in task_kwargs}
    robot_kwargs = {k: task_kwargs.pop(k) for k in _ROBOT_KWARGS if k in task_kwargs}
    if task_name in _TREADMILL_TASKS:
        arena = Treadmill(**arena_kwargs)
    elif arena_kwargs:
        raise ValueError(f"{sorted(arena_kwargs)} apply to treadmill tasks only, not {task_name!r}")
    else:
        arena = Floor()
    try:
        return Trot(arena=arena, robot=Laelaps(**robot_kwargs), energy_term=_TASK_ENERGY_TERMS[task_name],
                    **task_kwargs)
    except TypeError as e:  # unknown keyword: say which ones are valid
        raise ValueError(f"bad task_kwargs for {task_name!r}: {e}") from None


def load(domain_name: str, task_name: str, task_kwargs: Optional[Mapping[str, Any]] = None,
         environment_kwargs: Optional[Mapping[str, Any]] = None, visualize_reward: bool = False):
    """Returns a `LaelapsEnvironment` (a `composer.Environment`) for `domain_name`, `task_name`.

    Args:
      domain_name: "laelaps".
      task_name: one of `TASKS_BY_DOMAIN["laelaps"]`.
      task_kwargs: Trot arguments (weights, gains, rates, goal, ...), robot arguments (`drivetrain`: a mapping or a
        JSON file from `identify_friction`; `ankle_preload`; `total_mass`), treadmill arguments (`belt_speed`, ...),
        and `random` (seed or `np.random.RandomState`), as in dm_control.suite.
      environment_kwargs: `LaelapsEnvironment` arguments (e.g. `fast_path`, `time_limit`).
      visualize_reward: accepted for dm_control.suite compatibility; unused.
    """
    del visualize_reward
    _check_names(domain_name, task_name)
    task_kwargs = dict(task_kwargs or {})
    random_state = task_kwargs.pop("random", None)
    environment_kwargs = dict(environment_kwargs or {})
    task = build_task(task_name, **task_kwargs)
    # Half a physics step under the limit, so float accumulation cannot add an agent step (dmc_torchrl_facts 1.2).
    environment_kwargs.setdefault("time_limit", task.time_limit - 0.5 * task.physics_timestep)
    environment_kwargs.setdefault("random_state", random_state)
    return LaelapsEnvironment(task, **environment_kwargs)
