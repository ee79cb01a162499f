"""`laelaps_dmc.suite`: loads Laelaps II trotting environments, mirroring `dm_control.suite`.

    from laelaps_dmc.env import suite
    env = suite.load("laelaps", "trot_energy")

Tasks of the domain "laelaps" (paper section 4 compares the first four, `BENCHMARKING`):
  * trot                  - eq. (8) only (reward "progress"): the "no energy term" baseline;
  * trot_energy           - the paper's reward, eq. (9) with E_tot = E_act + E_el (eqs. 6-7);
  * trot_mech_energy      - the energy term with the mechanical actuation energy E_act only ("similar approaches");
  * trot_joint_accel      - a joint-acceleration penalty in place of the energy term (the paper's refs [3], [8]);
  * treadmill_trot_energy - trot_energy on the Treadmill arena, distances relative to the belt surface.
Beyond the paper's comparison (`EXTRA_TASKS`: the treadmill and these), with trot_energy's observations and
(but the last two) its reward:
  * trot_energy_gains     - the action also sets the PV gains: (Kp, Kv) of the hips and of the knees, 16 numbers
                            (the paper's future work; task argument `gains_in_action`, which puts the gains into
                            any other task's action too);
  * slope_trot_energy     - on an incline of `slope` degrees (default 6, positive uphill), progress and CoT along it
                            (`arenas.Slope`, `tasks.SlopeTrot`);
  * rough_trot_energy     - on a heightfield of bumps up to `amplitude` metres (default 0.03), redrawn every episode
                            from the episode's random state (`arenas.RoughFloor`);
  * terrain_trot_energy   - a slope, bumps or pushes drawn per episode at a curriculum level that rises with the
                            goals reached, with domain randomisation (`terrain.Terrain`, `terrain.TerrainTrot`;
                            task arguments `terrain_start_level`, `terrain_step`, `terrain_max_slope`, ...);
  * trot_cot, trot_cot_gains, terrain_trot_cot, treadmill_trot_cot - trot_energy, trot_energy_gains,
                            terrain_trot_energy and treadmill_trot_energy with the `energy_cot` reward: each step's energy
                            priced as the CoT prices it, -w_cot E_tot / (m g), so that an episode's return is linear
                            in its CoT (`laelaps_dmc.env.rewards`).
As in dm_control.suite, `ALL_TASKS` is every task, `BENCHMARKING + EXTRA_TASKS` (each task in exactly one of them).
"""

from __future__ import annotations

from typing import Any, Mapping, Optional

import collections

from laelaps_dmc.env.arenas import Floor, RoughFloor, Slope, Treadmill
from laelaps_dmc.env.config import TaskConfig
from laelaps_dmc.env.environment import LaelapsEnvironment
from laelaps_dmc.env.robot import Laelaps
from laelaps_dmc.env.tasks import SlopeTrot, Trot
from laelaps_dmc.env.terrain import Terrain, TerrainCurriculum, TerrainTrot

DOMAIN = "laelaps"

#: One task: the reward variant (`laelaps_dmc.env.rewards.REWARDS`), the arena class, the Task class, and the task
#: arguments its name fixes (`task_defaults`).
_Entry = collections.namedtuple("_Entry", ("reward", "arena", "task", "fixed"), defaults=((),))
#: The gains tasks' fixed argument: the action carries the PV gains.
_GAINS = (("gains_in_action", True),)
#: Task name -> (reward, arena class, Task class, fixed task arguments).
_TASKS = {
    "trot": _Entry("progress", Floor, Trot),
    "trot_energy": _Entry("energy_total", Floor, Trot),
    "trot_mech_energy": _Entry("energy_mechanical", Floor, Trot),
    "trot_joint_accel": _Entry("joint_accel", Floor, Trot),
    "treadmill_trot_energy": _Entry("energy_total", Treadmill, Trot),
    "trot_energy_gains": _Entry("energy_total", Floor, Trot, _GAINS),
    "slope_trot_energy": _Entry("energy_total", Slope, SlopeTrot),
    "rough_trot_energy": _Entry("energy_total", RoughFloor, Trot),
    "terrain_trot_energy": _Entry("energy_total", Terrain, TerrainTrot),
    "trot_cot": _Entry("energy_cot", Floor, Trot),
    "trot_cot_gains": _Entry("energy_cot", Floor, Trot, _GAINS),
    "terrain_trot_cot": _Entry("energy_cot", Terrain, TerrainTrot),
    "treadmill_trot_cot": _Entry("energy_cot", Treadmill, Trot),
}
#: The tasks on the terrain curriculum (`TerrainTrot`): their training resumes at its level and their evaluations
#: hold it at the top (`laelaps_dmc.training.build`).
CURRICULUM_TASKS = tuple(name for name, entry in _TASKS.items() if entry.task is TerrainTrot)
#: The changing treadmill a curriculum run's treadmill episodes use (`treadmill_companion`): the robustness
#: benchmark's, belt 0.25 +- 0.10 m/s with a new speed every 5 s (`laelaps_dmc.robustness`).
TREADMILL_EPISODE = {"belt_speed": 0.25, "belt_speed_change": 0.10, "belt_speed_interval": 5.0}


def treadmill_companion(task_name: str, task_kwargs: Mapping[str, Any]):
    """(task, task_kwargs) of the treadmill episodes mixed into a curriculum task's training (`RunConfig
    .treadmill_share`): the treadmill task with the same reward, `TREADMILL_EPISODE`'s belt, and the curriculum
    task's own arguments but those of its terrain (the curriculum's and the heightfield's)."""
    if task_name not in CURRICULUM_TASKS:
        raise ValueError(f"treadmill episodes mix into the curriculum tasks {list(CURRICULUM_TASKS)}, not "
                         f"{task_name!r}")
    reward = _TASKS[task_name].reward
    name = next(n for n, e in _TASKS.items() if e.arena is Treadmill and e.reward == reward)
    terrain_only = set(_CURRICULUM_KWARGS) | set(_ARENA_KWARGS[Terrain])
    return name, {**{k: v for k, v in task_kwargs.items() if k not in terrain_only}, **TREADMILL_EPISODE}


#: Task arguments of the terrain curriculum -> `TerrainCurriculum` fields.
_CURRICULUM_KWARGS = {"terrain_start_level": "start_level", "terrain_step": "step", "terrain_max_slope": "max_slope",
                      "terrain_max_amplitude": "max_amplitude", "terrain_max_push": "max_push",
                      "terrain_min_share": "min_share"}
_ARENA_KWARGS = {Floor: (), Treadmill: ("belt_speed", "deck_length", "deck_width", "deck_height", "belt_speed_change",
                                        "belt_speed_interval"),
                 Slope: ("slope",), RoughFloor: ("amplitude", "correlation_length"), Terrain: ("correlation_length",)}
_ROBOT_KWARGS = ("drivetrain", "ankle_preload", "total_mass")
_BENCHMARKING = ("trot", "trot_energy", "trot_mech_energy", "trot_joint_accel")

#: The tasks of the paper's comparison (level ground); the MJX backend runs these.
BENCHMARKING = tuple((DOMAIN, task) for task in _BENCHMARKING)
#: Every other task: the treadmill, the PV gains in the action, a slope, rough ground.
EXTRA_TASKS = tuple((DOMAIN, task) for task in _TASKS if task not in _BENCHMARKING)
#: dm_control.suite's name for the same split.
EXTRA = EXTRA_TASKS
#: (domain, task) pairs of every task, each once: what `load` accepts.
ALL_TASKS = BENCHMARKING + EXTRA_TASKS
#: Every task name by domain (what `load` accepts).
TASKS_BY_DOMAIN = {DOMAIN: tuple(task for _, task in ALL_TASKS)}


def _check_names(domain_name: str, task_name: str):
    if domain_name != DOMAIN:
        raise ValueError(f"unknown domain {domain_name!r}; valid domains: {[DOMAIN]}")
    if task_name not in _TASKS:
        raise ValueError(f"unknown task {task_name!r} for domain {DOMAIN!r}; valid tasks: {list(_TASKS)}")


def task_defaults(task_name: str) -> dict:
    """The task arguments the name `task_name` fixes (e.g. `gains_in_action` true on trot_energy_gains): a policy
    trained on it carries them to any other task it runs on (`laelaps_dmc.learning.policy.interface`)."""
    _check_names(DOMAIN, task_name)
    return dict(_TASKS[task_name].fixed)


def task_config(task_name: str, **task_kwargs) -> TaskConfig:
    """The `TaskConfig` of `task_name` with the task arguments of `task_kwargs` (robot / arena ones excluded)."""
    _check_names(DOMAIN, task_name)
    if "reward" in task_kwargs:
        raise ValueError(f"the reward is fixed by the task name ({task_name!r} uses {_TASKS[task_name][0]!r}); "
                         "choose another task instead")
    fixed = task_defaults(task_name)
    clash = {k: task_kwargs[k] for k, v in fixed.items() if k in task_kwargs and task_kwargs[k] != v}
    if clash:
        raise ValueError(f"{task_name!r} fixes {fixed}; {clash} is another task (without the gains: "
                         f"{task_name.replace('_gains', '')!r})")
    return TaskConfig.from_kwargs(reward=_TASKS[task_name][0], **{**task_kwargs, **fixed})


def build_task(task_name: str, **task_kwargs) -> Trot:
    """The Task of `task_name`, with robot, arena and task (`TaskConfig`) arguments in `task_kwargs`."""
    _check_names(DOMAIN, task_name)
    task_kwargs = dict(task_kwargs)
    entry = _TASKS[task_name]
    arena_cls = entry.arena
    all_arena_kwargs = {k for names in _ARENA_KWARGS.values() for k in names}
    arena_kwargs = {k: task_kwargs.pop(k) for k in _ARENA_KWARGS[arena_cls] if k in task_kwargs}
    wrong_arena = sorted(all_arena_kwargs & set(task_kwargs))
    if wrong_arena:
        raise ValueError(f"{wrong_arena} do not apply to {task_name!r} (its arena is {arena_cls.__name__})")
    robot_kwargs = {k: task_kwargs.pop(k) for k in _ROBOT_KWARGS if k in task_kwargs}
    curriculum_kwargs = {f: task_kwargs.pop(k) for k, f in _CURRICULUM_KWARGS.items() if k in task_kwargs}
    if curriculum_kwargs and entry.task is not TerrainTrot:
        raise ValueError(f"{sorted(k for k in _CURRICULUM_KWARGS if _CURRICULUM_KWARGS[k] in curriculum_kwargs)} "
                         f"apply only to {list(CURRICULUM_TASKS)}, not {task_name!r}")
    config = task_config(task_name, **task_kwargs)
    if entry.task is TerrainTrot:
        curriculum = TerrainCurriculum(**curriculum_kwargs)
        arena = Terrain(max_slope=curriculum.max_slope, max_amplitude=curriculum.max_amplitude, **arena_kwargs)
        return TerrainTrot(config=config, arena=arena, robot=Laelaps(**robot_kwargs), curriculum=curriculum)
    return entry.task(config=config, arena=arena_cls(**arena_kwargs), robot=Laelaps(**robot_kwargs))


def load(domain_name: str, task_name: str, task_kwargs: Optional[Mapping[str, Any]] = None,
         environment_kwargs: Optional[Mapping[str, Any]] = None, visualize_reward: bool = False):
    """Returns a `LaelapsEnvironment` (a `composer.Environment`) for `domain_name`, `task_name`.

    Args:
      domain_name: "laelaps".
      task_name: one of `TASKS_BY_DOMAIN["laelaps"]`.
      task_kwargs: `TaskConfig` fields (reward weights w_x, w_y, w_en, w_acc, eps; gait T_sw, T_st, b; gains kp,
        kv; rates; goal_distance; time_limit; ...), robot arguments (`drivetrain`: a mapping or a JSON file from
        `identify_friction`; `ankle_preload`; `total_mass`), arena arguments (treadmill: `belt_speed`, ...; slope:
        `slope` [deg]; rough: `amplitude` [m], `correlation_length` [m]), and `random` (seed or
        `np.random.RandomState`), as in dm_control.suite.
      environment_kwargs: `LaelapsEnvironment` arguments (e.g. `fast_path`, `time_limit`).
      visualize_reward: accepted for dm_control.suite compatibility; unused.
    """
    del visualize_reward
    _check_names(domain_name, task_name)
    task_kwargs = dict(task_kwargs or {})
    random_state = task_kwargs.pop("random", None)
    environment_kwargs = dict(environment_kwargs or {})
    task = build_task(task_name, **task_kwargs)
    # Half a physics step under the limit, so float accumulation cannot add an agent step (docs/sources.md,
    # "dm_control / MuJoCo / TorchRL behaviour we rely on", time-limit float accumulation).
    environment_kwargs.setdefault("time_limit", task.time_limit - 0.5 * task.physics_timestep)
    environment_kwargs.setdefault("random_state", random_state)
    return LaelapsEnvironment(task, **environment_kwargs)
