"""The action prior: where the agent's zero output lands in the physical action box (eq. 10).

The agent acts in [-1, 1]^n. With the `box` prior (the paper's SAC, SB3's rescaling) u = 0 is the middle of the
bounds. A prior p strictly inside the bounds (the task's nominal gait, or a tuned gait file) makes u = 0 map to p:

    a = p + u (high - p)   for u >= 0,        a = p + u (p - low)   for u < 0,

piecewise affine, so u = +-1 still reach the bounds and the box is the paper's. A learner then starts its search
from a gait that already trots instead of from the middle of the box.
"""

from __future__ import annotations

import os
from typing import Optional

import numpy as np

BOX = "box"
NOMINAL = "nominal"
TUNED = "tuned"
#: The gait `tuned` names: the CMA-ES result shipped in the repository (python -m laelaps_dmc.tune_gait).
TUNED_GAIT_FILE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "agents", "tuned_gait",
                               "gait.json")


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


def to_physical(u, low, high, prior: Optional[np.ndarray] = None) -> np.ndarray:
    """The physical action [m] of a normalised one u in [-1, 1]; `prior` None is the box's middle."""
    u, low, high = (np.asarray(v, np.float64) for v in (u, low, high))
    if prior is None:
        return (high + low) / 2 + (high - low) / 2 * u
    return prior + u * np.where(u >= 0, high - prior, prior - low)


def to_normalized(a, low, high, prior: Optional[np.ndarray] = None) -> np.ndarray:
    """The inverse of `to_physical`."""
    a, low, high = (np.asarray(v, np.float64) for v in (a, low, high))
    if prior is None:
        return (a - (high + low) / 2) / ((high - low) / 2)
    return (a - prior) / np.where(a >= prior, high - prior, prior - low)


def resolve(spec: str, low, high, nominal_action=None) -> Optional[np.ndarray]:
    """The prior named by `spec`: "box" -> None, "nominal" -> the task's nominal action, "tuned" -> the shipped
    tuned gait (TUNED_GAIT_FILE), else a gait JSON file."""
    if spec == BOX:
        return None
    if spec == NOMINAL:
        if nominal_action is None:
            raise ValueError("action_prior='nominal' needs the task's nominal action")
        return check(nominal_action, low, high)
    from laelaps_dmc.policy import load_constant_action
    if spec == TUNED:
        if not os.path.isfile(TUNED_GAIT_FILE):
            raise FileNotFoundError(f"action_prior='tuned' reads {TUNED_GAIT_FILE}, which this installation lacks "
                                    "(install from a clone of the repository, or pass the gait JSON's path)")
        spec = TUNED_GAIT_FILE
    try:
        return check(load_constant_action(spec, low, high), low, high)
    except FileNotFoundError:
        raise FileNotFoundError(f"action_prior={spec!r}: expected box, nominal, tuned or a gait JSON file with "
                                "\"action\"; the file does not exist") from None
