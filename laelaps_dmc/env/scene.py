"""`assets/scene.xml` as the one source of the simulation options, the ground friction and the `home` stance.

A plain MuJoCo user loads `assets/scene.xml`; the composer tasks and the friction test stand build their models in
Python (arenas, attached entities) and copy the scene's `<option>` block onto them with `apply_options`, so that
every path simulates with the same settings.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from typing import Dict, Tuple

import numpy as np

from laelaps_dmc.env.robot import asset_path

SCENE_FILE = "scene.xml"
HOME_KEY = "home"


@functools.lru_cache(maxsize=None)
def _root() -> ET.Element:
    return ET.parse(asset_path(SCENE_FILE)).getroot()


def options() -> Dict[str, str]:
    """The `<option>` attributes of scene.xml, as MJCF strings (e.g. {"timestep": "0.0002", ...})."""
    option = _root().find("option")
    if option is None:
        raise ValueError(f"{asset_path(SCENE_FILE)} has no <option> element")
    return dict(option.attrib)


def timestep() -> float:
    """The physics timestep of scene.xml [s] (0.2 ms: the paper's 5 kHz)."""
    return float(options()["timestep"])


def apply_options(mjcf_model, **overrides) -> None:
    """Sets the scene's `<option>` attributes (and `overrides`, e.g. gravity) on a dm_control MJCF model."""
    attributes = {**options(), **{k: v for k, v in overrides.items() if v is not None}}
    mjcf_model.option.set_attributes(**attributes)


def ground_friction() -> Tuple[float, float, float]:
    """(sliding, torsional, rolling) friction of the scene's floor geom."""
    for geom in _root().iter("geom"):
        if geom.get("name") == "floor":
            return tuple(float(v) for v in geom.get("friction").split())
    raise ValueError(f"{asset_path(SCENE_FILE)} has no geom named 'floor'")


@functools.lru_cache(maxsize=None)
def _home() -> Tuple[Dict[str, float], float]:
    import mujoco
    model = mujoco.MjModel.from_xml_path(asset_path(SCENE_FILE))
    key = model.key(HOME_KEY)
    joints = {}
    for j in range(model.njnt):
        if int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            joints[model.joint(j).name] = float(key.qpos[model.jnt_qposadr[j]])
    root = model.jnt_qposadr[model.joint("root").id]
    return joints, float(key.qpos[root + 2])


def home_joint_positions() -> Dict[str, float]:
    """Joint name (robot-local, e.g. "RF_hip") -> angle [rad] in the `home` keyframe."""
    return dict(_home()[0])


def home_height() -> float:
    """Trunk height above the ground in the `home` keyframe [m] (toes 2 mm above it)."""
    return _home()[1]


def home_qpos_for(joint_names) -> np.ndarray:
    """The home angles of `joint_names` (robot-local names), in that order."""
    joints = _home()[0]
    missing = [n for n in joint_names if n not in joints]
    if missing:
        raise ValueError(f"joints {missing} are not in the home keyframe of {SCENE_FILE}")
    return np.array([joints[n] for n in joint_names])
