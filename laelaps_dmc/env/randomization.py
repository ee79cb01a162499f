"""Domain randomisation: per-episode draws of the robot's and the ground's parameters, off by default.

Each parameter is multiplied by its own factor drawn uniformly from [1 - f, 1 + f] at every episode start, from the
episode's random state (so a seed repeats its draws), with `f` the fraction given as a task argument:

  * `randomize_mass`: every body of the robot (each segment its own factor; its inertia scales with it);
  * `randomize_friction`: the ground's sliding friction (one factor);
  * `randomize_torque_constant`, `randomize_resistance`: K_T [N m/A] and R [ohm] of each actuator, which set the
    Joule losses E_el of eq. (6) (and so the energy reward and the CoT);
  * `randomize_gains`: the PV stiffness Kp and damping Kv of each actuator (separate factors).

With every fraction 0 nothing is drawn, and the random state's sequence is the one of the unrandomised task.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Dict

import numpy as np

#: Fractions must leave every factor positive: f < 1.
MAX_FRACTION = 0.9
#: Task argument name (`suite.load` task_kwargs) -> field of `DomainRandomization`.
KWARGS = {
    "randomize_mass": "mass",
    "randomize_friction": "friction",
    "randomize_torque_constant": "torque_constant",
    "randomize_resistance": "resistance",
    "randomize_gains": "gains",
}


@dataclasses.dataclass(frozen=True)
class DomainRandomization:
    """Half-widths f of the uniform factors [1 - f, 1 + f], each in [0, `MAX_FRACTION`]; 0 disables a parameter."""

    mass: float = 0.0
    """Each robot body's mass and inertia."""
    friction: float = 0.0
    """The ground's sliding friction."""
    torque_constant: float = 0.0
    """Each actuator's torque constant K_T."""
    resistance: float = 0.0
    """Each actuator's winding resistance R."""
    gains: float = 0.0
    """Each actuator's PV Kp and Kv."""

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            name = next(k for k, v in KWARGS.items() if v == field.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) \
                    or not 0.0 <= value <= MAX_FRACTION:
                raise ValueError(f"{name}={value!r} must be a fraction in [0, {MAX_FRACTION}] (factors are drawn "
                                 "from [1 - f, 1 + f])")
            object.__setattr__(self, field.name, float(value))

    @property
    def enabled(self) -> bool:
        return any(getattr(self, f.name) > 0 for f in dataclasses.fields(self))

    @classmethod
    def from_kwargs(cls, kwargs: Dict) -> "DomainRandomization":
        """Pops the `KWARGS` names out of `kwargs` into a DomainRandomization."""
        return cls(**{field: kwargs.pop(name) for name, field in KWARGS.items() if name in kwargs})

    def to_kwargs(self) -> Dict[str, float]:
        return {name: getattr(self, field) for name, field in KWARGS.items()}

    def draw(self, random_state, n_bodies: int, n_actuators: int) -> "Draw":
        """This episode's factors, drawn in a fixed order (a parameter with f = 0 draws nothing and reads 1)."""

        def factors(fraction, n):
            return random_state.uniform(1 - fraction, 1 + fraction, n) if fraction > 0 else np.ones(n)

        return Draw(mass=factors(self.mass, n_bodies), friction=float(factors(self.friction, 1)[0]),
                    torque_constant=factors(self.torque_constant, n_actuators),
                    resistance=factors(self.resistance, n_actuators), kp=factors(self.gains, n_actuators),
                    kv=factors(self.gains, n_actuators))


@dataclasses.dataclass(frozen=True)
class Draw:
    """One episode's multiplicative factors: per robot body, the ground, and per actuator (actuator order)."""

    mass: np.ndarray
    friction: float
    torque_constant: np.ndarray
    resistance: np.ndarray
    kp: np.ndarray
    kv: np.ndarray
