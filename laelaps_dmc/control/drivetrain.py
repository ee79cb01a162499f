"""The Laelaps II drivetrain: one table per actuation-unit type (hip, knee).

Each actuation unit is motor -> planetary gearbox -> 48/26 timing belt (paper section 2.1, Fig. 1b). This module is
the single source of the drivetrain numbers for both the MJCF (armature, damping, frictionloss, torque limits) and
the energy bookkeeping (motor-side torque and speed, K_T, R; paper eq. 6).

Units are SI throughout. Joint-side quantities are at the actuation unit's output shaft (the robot joint); motor-side
quantities are at the motor shaft.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from typing import Any, Mapping, Union

import numpy as np

#: The two actuation-unit types; the knee unit drives the transmission arm of the knee parallelogram.
JOINT_TYPES = ("hip", "knee")

BELT_RATIO = 48.0 / 26.0  # paper section 2.1 ("26/48 reduction ratio")


@dataclasses.dataclass(frozen=True)
class ActuationUnit:
    """One actuation unit (motor + gearbox + belt) and the friction of the joint it drives.

    Attributes:
      gearbox_ratio: planetary reduction (dimensionless), e.g. 343/8.
      belt_ratio: timing-belt reduction (dimensionless), 48/26.
      rotor_inertia: motor rotor inertia J_rotor [kg m^2].
      torque_constant: motor torque constant K_T [N m / A].
      winding_resistance: motor terminal resistance R [ohm].
      viscous_friction: f1 of eq. (2), joint side [N m s / rad] (MJCF `damping`).
      coulomb_friction: f2 of eq. (2), joint side [N m] (MJCF `frictionloss`).
      torque_limit: peak output torque at the joint [N m] (actuator saturation).
    """

    gearbox_ratio: float
    belt_ratio: float
    rotor_inertia: float
    torque_constant: float
    winding_resistance: float
    viscous_friction: float
    coulomb_friction: float
    torque_limit: float

    def __post_init__(self):
        for field in ("gearbox_ratio", "belt_ratio", "rotor_inertia", "torque_constant", "winding_resistance",
                      "torque_limit"):
            value = getattr(self, field)
            if not _is_finite_number(value) or value <= 0:
                raise ValueError(f"drivetrain parameter {field}={value!r} must be a finite number > 0")
        for field in ("viscous_friction", "coulomb_friction"):
            value = getattr(self, field)
            if not _is_finite_number(value) or value < 0:
                raise ValueError(f"drivetrain parameter {field}={value!r} must be a finite number >= 0")

    @property
    def ratio(self) -> float:
        """Total reduction n = gearbox x belt (motor speed / joint speed)."""
        return self.gearbox_ratio * self.belt_ratio

    @property
    def armature(self) -> float:
        """Reflected rotor inertia J_rotor n^2 at the joint [kg m^2] (MJCF `armature`)."""
        return self.rotor_inertia * self.ratio**2


def _is_finite_number(value) -> bool:
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool) and \
        math.isfinite(float(value))


# Defaults. Paper numbers win; every other number is cited in docs/sources.md ("Drivetrain: hip",
# "Drivetrain: knee", "Friction") or marked ASSUMED there.
DEFAULT_HIP = ActuationUnit(
    gearbox_ratio=343.0 / 8.0,     # paper 2.1: GP52C 8/343
    belt_ratio=BELT_RATIO,
    rotor_inertia=2.09e-5,         # EC45 250 W rotor, 209 g cm^2 (Laelaps-II-simulator main.m Irotor1)
    torque_constant=0.0529,        # ASSUMED: 2x the 24 V winding's 26.4 mN m/A (48 V winding not found)
    winding_resistance=0.345,      # ASSUMED: K_M = 0.09 N m/sqrt(W), 25 % below the RE50's 0.12
    viscous_friction=0.1,          # ASSUMED until identified (docs/sources.md, Friction)
    coulomb_friction=0.6,          # ASSUMED: Laelaps I joint static friction (docs/sources.md, Friction)
    torque_limit=70.21,            # paper 2.2
)
DEFAULT_KNEE = ActuationUnit(
    gearbox_ratio=637.0 / 12.0,    # paper 2.1: GP52C 12/637
    belt_ratio=BELT_RATIO,
    rotor_inertia=5.42e-5,         # RE50 200 W rotor, 542 g cm^2 (Laelaps-II-simulator main.m Irotor2)
    torque_constant=0.0934,        # RE50 48 V: 93.4 mN m/A (SECONDARY; docs/sources.md, Drivetrain: knee)
    winding_resistance=0.608,      # RE50 48 V: 0.608 ohm (SECONDARY; docs/sources.md, Drivetrain: knee)
    viscous_friction=0.1,
    coulomb_friction=0.6,
    torque_limit=109.76,           # paper 2.2
)


@dataclasses.dataclass(frozen=True)
class Drivetrain:
    """The drivetrain of the whole robot: one `ActuationUnit` per joint type."""

    hip: ActuationUnit = DEFAULT_HIP
    knee: ActuationUnit = DEFAULT_KNEE

    def unit(self, joint_type: str) -> ActuationUnit:
        if joint_type not in JOINT_TYPES:
            raise ValueError(f"unknown joint type {joint_type!r}; expected one of {JOINT_TYPES}")
        return getattr(self, joint_type)

    def replace(self, overrides: Mapping[str, Mapping[str, Any]]) -> "Drivetrain":
        """Returns a copy with per-joint-type field overrides, e.g. {"hip": {"viscous_friction": 0.3}}."""
        if not isinstance(overrides, Mapping):
            raise ValueError(f"drivetrain overrides must be a mapping of joint type to fields, got {overrides!r}")
        fields = {f.name for f in dataclasses.fields(ActuationUnit)}
        units = {}
        for joint_type, unit_overrides in overrides.items():
            if joint_type not in JOINT_TYPES:
                raise ValueError(f"unknown drivetrain joint type {joint_type!r}; expected one of {JOINT_TYPES}")
            if not isinstance(unit_overrides, Mapping):
                raise ValueError(f"drivetrain[{joint_type!r}] must be a mapping of fields, got {unit_overrides!r}")
            unknown = set(unit_overrides) - fields
            if unknown:
                raise ValueError(f"unknown drivetrain field(s) {sorted(unknown)} for {joint_type!r}; "
                                 f"expected some of {sorted(fields)}")
            units[joint_type] = dataclasses.replace(self.unit(joint_type), **unit_overrides)
        return dataclasses.replace(self, **units)

    def to_dict(self) -> dict:
        return {jt: dataclasses.asdict(self.unit(jt)) for jt in JOINT_TYPES}

    def save_json(self, path: str) -> None:
        with open(path, "w") as f:
            json.dump(self.to_dict(), f, indent=2)

    def per_actuator(self, field: str, joint_types) -> np.ndarray:
        """A field or property (e.g. "ratio") per actuator, for actuators of the given joint types in order."""
        return np.array([getattr(self.unit(jt), field) for jt in joint_types], dtype=float)


DrivetrainSpec = Union[None, Drivetrain, Mapping[str, Any], str, os.PathLike]


def load_drivetrain(spec: DrivetrainSpec = None) -> Drivetrain:
    """Builds a `Drivetrain` from None (defaults), a `Drivetrain`, a mapping of overrides or a JSON file path.

    The JSON file holds `{"hip": {field: value, ...}, "knee": {...}}` with any subset of the `ActuationUnit` fields,
    as written by `python -m laelaps_dmc.identify_friction --output params.json`. Other top-level keys (e.g. the fit
    report under "fit") are ignored.
    """
    if spec is None:
        return Drivetrain()
    if isinstance(spec, Drivetrain):
        return spec
    if isinstance(spec, (str, os.PathLike)):
        path = os.fspath(spec)
        if not os.path.isfile(path):
            raise ValueError(f"drivetrain file {path!r} does not exist")
        try:
            with open(path) as f:
                data = json.load(f)
        except json.JSONDecodeError as e:
            raise ValueError(f"drivetrain file {path!r} is not valid JSON: {e}") from None
        if not isinstance(data, Mapping):
            raise ValueError(f"drivetrain file {path!r} must hold a JSON object, got {type(data).__name__}")
        spec = {k: v for k, v in data.items() if k in JOINT_TYPES}
        if not spec:
            raise ValueError(f"drivetrain file {path!r} has none of the joint types {JOINT_TYPES}")
    return Drivetrain().replace(spec)
