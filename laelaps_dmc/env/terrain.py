"""Training across conditions: one heightfield that is a slope, rough ground or both, a per-episode condition drawn
at a difficulty level, and the curriculum that raises the level as the robot succeeds (`terrain_trot_energy`).

The field's practice: legged_gym trains ANYmal and its kin on terrain levels, each robot moving a level up when it
walked far enough and down when it did not (`terrain.curriculum`), with pushes and domain randomisation on top;
MuJoCo Playground's rough-terrain locomotion tasks do the same on heightfields. Here:

  * the arena (`Terrain`) is `RoughFloor`'s heightfield plus an incline through the spawn point, both redrawn in place
    at every episode start (no recompile), so one environment covers level ground, slopes and bumps;
  * the condition of an episode (`TerrainCurriculum.condition`): one kind drawn uniformly from slope, rough ground
    and pushes, its size uniform between `min_share` (0 by default) and 1 of the level's share of the benchmark's
    hardest (8 deg either way, 6 cm bumps, 10 N s pushes; `laelaps_dmc.robustness`), and domain randomisation at
    the level's share of the benchmark's fractions on every episode;
  * the level ell in [0, 1] moves by `step` after every episode: up when the goal was reached, down otherwise (a
    fall, leaving the field or the time limit). Each environment keeps its own level, as each legged_gym robot does;
    `start_level` sets where it begins (a resumed run passes its last level).

Everything is drawn from the episode's random state, so a seed and a starting level repeat the episodes.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Tuple

import numpy as np

from laelaps_dmc.env import metrics as metrics_lib
from laelaps_dmc.env.arenas import MAX_SLOPE_DEG, RoughFloor, _check_number
from laelaps_dmc.env.randomization import DomainRandomization
from laelaps_dmc.env.tasks import Trot

#: The condition kinds a level draws from.
KINDS = ("slope", "rough", "push")


class Terrain(RoughFloor):
    """A heightfield whose incline [deg] and bump amplitude [m] are set per episode (`set_condition`).

    Heights are x tan(theta) plus `RoughFloor`'s bumps (faded to level around the spawn point), so the incline
    passes through the origin like `Slope`'s plane; progress is measured along it (`track_position`).

    Args:
      max_slope: largest |incline| any episode may ask for [deg]; sizes the heightfield's vertical range.
      max_amplitude: largest bump amplitude any episode may ask for [m].
      (the rest as `RoughFloor`)
    """

    def _build(self, name: str = "terrain", max_slope: float = 8.0, max_amplitude: float = 0.06,
               correlation_length: float = 0.15, size=(8.0, 4.0), resolution: float = 0.04,
               flat_radius: float = 0.5):
        super()._build(name=name, amplitude=max_amplitude, correlation_length=correlation_length, size=size,
                       resolution=resolution, flat_radius=flat_radius)
        self._max_slope = _check_number("Terrain", "max_slope", max_slope, 0.0, MAX_SLOPE_DEG)
        far = max(abs(self._centre_x - self._half[0]), abs(self._centre_x + self._half[0]))  # farthest x [m]
        self._half_range = far * math.tan(math.radians(self._max_slope)) + self._amplitude + 0.01
        self._hfield.size = [self._half[0], self._half[1], 2 * self._half_range, 0.1]
        self._ground_geom.pos = [self._centre_x, 0, -self._half_range]
        self._slope_deg, self._episode_amplitude = 0.0, 0.0

    def set_condition(self, slope_deg: float, amplitude: float) -> None:
        """The next episode's incline [deg] and bump amplitude [m] (drawn when the episode starts)."""
        self._slope_deg = _check_number("Terrain", "slope", slope_deg, -self._max_slope, self._max_slope)
        self._episode_amplitude = _check_number("Terrain", "amplitude", amplitude, 0.0, self._amplitude)

    @property
    def slope(self) -> float:
        """This episode's incline [deg], positive uphill along +x."""
        return self._slope_deg

    @property
    def amplitude(self) -> float:
        """This episode's largest bump height [m]."""
        return self._episode_amplitude

    @property
    def inclination(self) -> float:
        return math.radians(self._slope_deg)

    def draw_heights(self, random_state) -> None:
        x, _ = self._grid()
        bumps = self._bumps(random_state, self._episode_amplitude) if self._episode_amplitude > 0 else 0.0
        self._heights = np.tan(self.inclination) * x[None, :] + bumps * np.ones((self._nrow, self._ncol))

    def track_position(self, physics, xpos) -> Tuple[float, float]:
        """(distance along the incline, lateral) [m], as on `Slope`."""
        theta = self.inclination
        return float(xpos[0] * np.cos(theta) + xpos[2] * np.sin(theta)), float(xpos[1])


#: The documented domain-randomisation fractions (docs/tasks.md), reached at level 1.
FULL_RANDOMIZATION = DomainRandomization(mass=0.1, friction=0.3, torque_constant=0.1, resistance=0.1, gains=0.2)


@dataclasses.dataclass(frozen=True)
class Condition:
    """One episode's condition: its kind, incline [deg], bump amplitude [m], push impulse [N s] and randomisation."""

    kind: str
    slope: float
    amplitude: float
    push: float
    randomization: DomainRandomization


@dataclasses.dataclass(frozen=True)
class TerrainCurriculum:
    """Difficulty levels in [0, 1] and the conditions they draw (the module docstring)."""

    max_slope: float = 8.0
    """Incline at level 1 [deg], either way."""
    max_amplitude: float = 0.06
    """Bump amplitude at level 1 [m]."""
    max_push: float = 10.0
    """Push impulse at level 1 [N s]."""
    randomization: DomainRandomization = FULL_RANDOMIZATION
    """Domain randomisation fractions at level 1 (scaled by the level)."""
    step: float = 0.05
    """Level change after each episode (20 successes from level 0 to 1)."""
    start_level: float = 0.0
    """The level of the first episode."""
    min_share: float = 0.0
    """The smallest share of the level's largest size an episode draws: sizes are uniform in [min_share, 1] of it.
    0 draws uniformly up to the largest, so at level 1 the benchmark's hardest sizes (6 cm, 8 deg) are the rarest;
    legged_gym's levels each hold one size, which min_share 1 is."""

    def __post_init__(self):
        for name, high in (("max_slope", MAX_SLOPE_DEG), ("max_amplitude", 0.10), ("max_push", 100.0),
                           ("step", 1.0), ("start_level", 1.0), ("min_share", 1.0)):
            _check_number("TerrainCurriculum", name, getattr(self, name), 0.0, high)

    def condition(self, level: float, random_state) -> Condition:
        """The condition of an episode at `level`, drawn from `random_state` in a fixed order."""
        kind = KINDS[int(random_state.randint(len(KINDS)))]
        u = float(random_state.uniform())  # one draw whatever min_share, so the draw order is fixed
        lo = self.min_share
        size = lo + (1.0 - lo) * u  # the share of the level's largest size
        # A slope's sign and share from the same draw: 2u - 1 in [-1, 1], its magnitude lifted to [min_share, 1].
        incline = math.copysign(lo + (1.0 - lo) * abs(2 * u - 1), 2 * u - 1)
        scaled = DomainRandomization(**{f.name: level * getattr(self.randomization, f.name)
                                        for f in dataclasses.fields(DomainRandomization)})
        return Condition(kind=kind,
                         slope=level * self.max_slope * incline if kind == "slope" else 0.0,
                         amplitude=level * self.max_amplitude * size if kind == "rough" else 0.0,
                         push=level * self.max_push * size if kind == "push" else 0.0, randomization=scaled)

    def next_level(self, level: float, reached_goal: bool) -> float:
        return float(np.clip(level + (self.step if reached_goal else -self.step), 0.0, 1.0))


TERRAIN_METRICS = (
    metrics_lib.Metric("terrain_level", "1", "curriculum level of the episode (0: flat, 1: the hardest)"),
    metrics_lib.Metric("terrain_slope", "deg", "incline of the episode's terrain (positive uphill)"),
    metrics_lib.Metric("terrain_amplitude", "m", "bump amplitude of the episode's terrain"),
    metrics_lib.Metric("terrain_push", "N s", "impulse of the episode's lateral pushes"),
)


class TerrainTrot(Trot):
    """`Trot` on a `Terrain` whose condition comes from a `TerrainCurriculum` at every episode start.

    The base config's push and randomisation are replaced per episode by the condition's; every other setting
    (reward, gait, rates) is the config's. The level is in the metrics (`TERRAIN_METRICS`).
    """

    extra_metrics = TERRAIN_METRICS

    def __init__(self, config=None, arena: Optional[Terrain] = None, robot=None,
                 curriculum: Optional[TerrainCurriculum] = None):
        self._curriculum = curriculum if curriculum is not None else TerrainCurriculum()
        c = self._curriculum
        arena = arena if arena is not None else Terrain(max_slope=c.max_slope, max_amplitude=c.max_amplitude)
        super().__init__(config=config, arena=arena, robot=robot)
        self._base_config = self._config
        self._level = float(c.start_level)
        self._episodes = 0
        self._condition = None

    @property
    def curriculum(self) -> TerrainCurriculum:
        return self._curriculum

    @property
    def level(self) -> float:
        """The curriculum level of the current episode."""
        return self._level

    @property
    def condition(self) -> Optional[Condition]:
        return self._condition

    def initialize_episode(self, physics, random_state):
        if self._episodes:  # the last episode's outcome moves the level
            self._level = self._curriculum.next_level(self._level, self._reached_goal)
        self._episodes += 1
        cond = self._curriculum.condition(self._level, random_state)
        self._condition = cond
        self._arena.set_condition(cond.slope, cond.amplitude)
        self._config = dataclasses.replace(self._base_config, push=cond.push, randomization=cond.randomization)
        if not cond.randomization.enabled:  # undo an earlier episode's draw (zero fractions draw nothing)
            self._randomize(physics, random_state)
        super().initialize_episode(physics, random_state)

    def _extra_metric_values(self, physics, step):
        cond = self._condition
        return {**super()._extra_metric_values(physics, step), "terrain_level": self._level, "terrain_slope": cond.slope if cond else 0.0,
                "terrain_amplitude": cond.amplitude if cond else 0.0, "terrain_push": cond.push if cond else 0.0}
