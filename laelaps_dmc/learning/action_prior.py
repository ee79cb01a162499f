"""The action prior: where the agent's zero output lands in the physical action box (eq. 10).

The agent acts in [-1, 1]^n. With the `box` prior (the paper's SAC, SB3's rescaling) u = 0 is the middle of the
bounds. A prior p strictly inside the bounds (the task's nominal gait, or a tuned gait file) makes u = 0 map to p:

    a = p + u (high - p)   for u >= 0,        a = p + u (p - low)   for u < 0,

piecewise affine, so u = +-1 still reach the bounds and the box is the paper's. A learner then starts its search
from a gait that already trots instead of from the middle of the box.

That map is steep on the far side of a prior near a bound and flat on the near side: the tuned gaits sit in
corners of the box (CMA-ES's x0 of agents/tuned_gait/gait.json is 1/1395 of its range from the lower bound, the
gait-plus-gains' knee Kp 1/1297), so the same change of u moves x0 1395 times further inward than outward, the
exploration noise SAC draws in u is the same lopsided walk into the box, and the bound itself is reached only at
u = -1, where tanh's saturation costs the policy all its entropy (BUILD_NOTES, "From scratch: the entropy target
keeps SAC off the efficient corner"). The `symmetric` map (`PRIOR_MAPS`) scales both sides by the far side's
range and clips at the bounds:

    a = clip(p + u s, low, high),   s = max(high - p, p - low),

so u = +-1 still reach the whole box, a change of u moves the action as far either way, and the near bound is met at
|u| = (p - low) / s, inside tanh's linear range: beyond it a policy can keep its entropy in u and still act exactly
at the bound.
"""

from __future__ import annotations

import json
import logging
import os
from typing import Optional

import numpy as np

BOX = "box"
#: How the agent's u in [-1, 1] maps onto the action around a prior: `piecewise` (each side of the prior scaled to
#: its bound, the default) or `symmetric` (both sides scaled by the far side's range, clipped at the bounds).
PIECEWISE, SYMMETRIC = "piecewise", "symmetric"
PRIOR_MAPS = (PIECEWISE, SYMMETRIC)
NOMINAL = "nominal"
TUNED = "tuned"
#: How far inside the bounds `resolve` moves a named or file prior that lies on (or within this of) one, as a fraction
#: of the bound's range. CMA-ES (tune_gait) and the task's defaults can sit exactly on a bound (trot_energy_gains'
#: default knee Kv 60 N m s/rad is its lower bound), where one side of the map would collapse to a point; 1e-4 of the
#: range moves the shipped tuned gait not at all (its x0 is 5e-4 of the range inside) and a gain by ~0.01.
BOUND_MARGIN = 1e-4
_AGENTS = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "agents")
#: The gait `tuned` names: the CMA-ES result shipped in the repository (python -m laelaps_dmc.tune_gait).
TUNED_GAIT_FILE = os.path.join(_AGENTS, "tuned_gait", "gait.json")
#: What `tuned` names on a task whose action also sets the PV gains (16 numbers): the gait tuned with its gains.
TUNED_GAINS_FILE = os.path.join(_AGENTS, "tuned_gait_gains", "gait.json")
#: `tuned` per action size: the CMA-ES constant of that action space.
TUNED_FILES = {12: TUNED_GAIT_FILE, 16: TUNED_GAINS_FILE}


def check(prior, low, high) -> np.ndarray:
    """`prior` as float64, shape and strict interior checked (a prior on a bound would make one side degenerate)."""
    prior = np.asarray(prior, np.float64)
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
    if prior.shape != low.shape:
        raise ValueError(f"action prior has shape {prior.shape}; the action has {low.shape}")
    bad = ~np.isfinite(prior) | (prior <= low) | (prior >= high)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"action prior entry {i} = {prior[i]!r} must lie strictly inside the action bounds "
                         f"({low[i]:g}, {high[i]:g})")
    return prior


def residual_box(prior, low, high, fraction: float):
    """The action box of a residual learner: `prior` +- `fraction` of each entry's range (high - low), within the
    bounds (float64 lower, upper).

    The agent's [-1, 1] then spans only this neighbourhood of the prior (the prior still at its 0), so its first,
    least informed updates cannot leave the gait the prior encodes: residual policy learning (Silver et al.,
    "Residual Policy Learning", arXiv:1812.06298, 2018; Johannink et al., "Residual Reinforcement Learning for Robot
    Control", ICRA 2019), with the residual bounded. `fraction` 1 (or more) gives back the whole box.
    """
    prior = check(prior, low, high)
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
    if not (isinstance(fraction, (int, float)) and np.isfinite(fraction) and fraction > 0):
        raise ValueError(f"residual box fraction {fraction!r} must be a finite number > 0 (a share of each "
                         "entry's range)")
    half = fraction * (high - low)
    return np.maximum(low, prior - half), np.minimum(high, prior + half)


def check_map(prior_map: str) -> str:
    if prior_map not in PRIOR_MAPS:
        raise ValueError(f"prior map {prior_map!r}: not one of {', '.join(PRIOR_MAPS)}")
    return prior_map


def scales(low, high, prior, prior_map: str = PIECEWISE):
    """(scale_up, scale_down): how far the action moves per unit of u above and below `prior` (the module
    docstring's maps; `symmetric` has one scale, the far side's range)."""
    low, high, prior = (np.asarray(v, np.float64) for v in (low, high, prior))
    up, down = high - prior, prior - low
    if check_map(prior_map) == SYMMETRIC:
        up = down = np.maximum(up, down)
    return up, down


def to_physical(u, low, high, prior: Optional[np.ndarray] = None, prior_map: str = PIECEWISE) -> np.ndarray:
    """The physical action [m] of a normalised one u in [-1, 1]; `prior` None is the box's middle."""
    u, low, high = (np.asarray(v, np.float64) for v in (u, low, high))
    if prior is None:
        return (high + low) / 2 + (high - low) / 2 * u
    up, down = scales(low, high, prior, prior_map)
    return np.clip(prior + u * np.where(u >= 0, up, down), low, high)  # (the piecewise map never leaves the box)


def to_normalized(a, low, high, prior: Optional[np.ndarray] = None, prior_map: str = PIECEWISE) -> np.ndarray:
    """The inverse of `to_physical` (under the symmetric map, of its unclipped part: a bound maps to where the clip
    starts)."""
    a, low, high = (np.asarray(v, np.float64) for v in (a, low, high))
    if prior is None:
        return (a - (high + low) / 2) / ((high - low) / 2)
    up, down = scales(low, high, prior, prior_map)
    return (a - prior) / np.where(a >= prior, up, down)


def resolve(spec: str, low, high, nominal_action=None) -> Optional[np.ndarray]:
    """The prior named by `spec`: "box" -> None, "nominal" -> the task's nominal action, "tuned" -> the shipped
    CMA-ES constant of the action's size (`TUNED_FILES`: the tuned gait, or on a gains task the gait tuned with its
    gains), else a gait JSON file."""
    if spec == BOX:
        return None
    if spec == NOMINAL:
        if nominal_action is None:
            raise ValueError("action_prior='nominal' needs the task's nominal action")
        return check(inside(nominal_action, low, high, spec), low, high)
    if spec == TUNED:
        size = int(np.size(low))
        if size not in TUNED_FILES:
            raise ValueError(f"action_prior='tuned' names a tuned constant for actions of {sorted(TUNED_FILES)} "
                             f"numbers; this action has {size}: pass a gait JSON file")
        path = TUNED_FILES[size]
        if not os.path.isfile(path):
            raise FileNotFoundError(f"action_prior='tuned' reads {path}, which this installation lacks "
                                    "(install from a clone of the repository, or pass the gait JSON's path)")
        spec = path
    try:
        return check(inside(load_constant_action(spec, low, high), low, high, spec), low, high)
    except FileNotFoundError:
        raise FileNotFoundError(f"action_prior={spec!r}: expected box, nominal, tuned or a gait JSON file with "
                                "\"action\"; the file does not exist") from None


def inside(prior, low, high, name: str = "prior") -> np.ndarray:
    """`prior` with each entry on a bound, or within `BOUND_MARGIN` of its range from one, moved to that margin
    (logged): a prior within the bounds always maps both halves of [-1, 1] onto a segment."""
    prior, low, high = (np.asarray(v, np.float64) for v in (prior, low, high))
    margin = BOUND_MARGIN * (high - low)
    moved = np.clip(prior, low + margin, high - margin)
    changed = np.flatnonzero(moved != prior)
    if changed.size:
        logging.warning("action prior %s: entries %s lie on or next to a bound; moved %s of the range inside "
                        "(%s)", name, changed.tolist(), BOUND_MARGIN,
                        ", ".join(f"[{i}] {prior[i]:.6g} -> {moved[i]:.6g}" for i in changed))
    return moved


def load_constant_action(path, lower=None, upper=None) -> np.ndarray:
    """The "action" of a JSON file as a float64 (12,) array [m], checked for shape, finiteness and the bounds.

    Args:
      path: a JSON file holding an object with "action": 12 numbers (x0, y0, a per leg, RF, RH, LF, LH), then on a
        gains task its gains (4; on a task with `phase_gains` 8, stance then swing, or 4 that act in both phases).
      lower, upper: the task's action bounds (`env.action_spec()`); None skips the bounds check.

    Raises:
      FileNotFoundError: `path` does not exist.
      ValueError: not JSON, no "action", wrong shape, non-finite or out-of-bounds entries (named).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"constant-action file {path} does not exist (give constant:PATH.json)")
    try:
        with open(path) as f:
            data = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"constant-action file {path} is not valid JSON: {e}") from None
    if not isinstance(data, dict) or "action" not in data:
        raise ValueError(f"constant-action file {path} has no \"action\" entry (expected a JSON object with "
                         "\"action\": 12 numbers)")
    try:
        action = np.asarray(data["action"], dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"constant-action file {path}: \"action\" must be 12 numbers, "
                         f"got {data['action']!r}") from None
    # 16 on trot_energy_gains (the gait, then the gains), 20 with phase_gains (then the swing phase's gains)
    expected = (12,) if lower is None else np.shape(lower)
    if expected == (20,) and action.shape == (16,):  # one set of gains: the same set in stance and in swing
        action = np.concatenate([action, action[12:]])
    if action.shape != expected:
        raise ValueError(f"constant-action file {path}: \"action\" has shape {action.shape}; expected {expected}: "
                         "(x0, y0, a) for RF, RH, LF, LH" + (", then the PV gains" if expected[0] > 12 else ""))
    if not np.all(np.isfinite(action)):
        raise ValueError(f"constant-action file {path}: \"action\" has non-finite entries at indices "
                         f"{np.flatnonzero(~np.isfinite(action)).tolist()}")
    if lower is not None and upper is not None:
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        bad = np.flatnonzero((action < lower - 1e-12) | (action > upper + 1e-12))
        if bad.size:
            entries = ", ".join(f"[{i}]={action[i]:.4g} not in [{lower[i]:.4g}, {upper[i]:.4g}]" for i in bad)
            raise ValueError(f"constant-action file {path}: \"action\" is outside the task's action bounds: {entries}")
    return action
