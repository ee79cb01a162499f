"""Lateral pushes: force impulses on the trunk at random times, the disturbance of the robustness benchmark.

A push of impulse J [N s] is a constant horizontal force F = J / duration along +y or -y (a fair coin) applied to the
trunk's centre of mass for `duration` seconds, so the trunk's lateral momentum changes by J (40 kg robot: 10 N s is
0.25 m/s). The first push starts after a gap drawn uniformly from `interval` [s], each next one the same way after
the previous one's end, until the episode's time limit. legged_gym pushes its robots the same way in training
(`domain_rand.push_robots`, every `push_interval_s`, up to `max_push_vel_xy`), as a velocity change; an impulse is
the same with the mass made explicit, and a force over 0.1 s lets the contacts and the controller see it arrive.

The schedule is drawn once per episode from the episode's random state, after every other draw of the episode, so a
seed's initial state, goal and domain randomisation are the same with and without pushes.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Tuple

import numpy as np

#: Largest accepted impulse [N s] (2.5 m/s of lateral velocity on the 40 kg robot: beyond a disturbance).
MAX_PUSH = 100.0


@dataclasses.dataclass(frozen=True)
class PushSchedule:
    """One episode's pushes: start times [s], durations [s] and lateral forces [N] (signed, along y)."""

    start: np.ndarray
    duration: float
    force: np.ndarray

    @classmethod
    def draw(cls, random_state, impulse: float, interval: Tuple[float, float], duration: float,
             time_limit: float) -> "PushSchedule":
        """The pushes of an episode of `time_limit` seconds: gaps uniform in `interval`, signs by a fair coin."""
        starts, signs = [], []
        t = 0.0
        while True:
            t += random_state.uniform(interval[0], interval[1])
            if t >= time_limit:
                break
            starts.append(t)
            signs.append(1.0 if random_state.uniform() < 0.5 else -1.0)
            t += duration
        return cls(start=np.array(starts), duration=float(duration), force=impulse / duration * np.array(signs))

    def force_at(self, t: float) -> float:
        """The lateral force [N] acting at time `t` [s] since the episode start (0 between pushes)."""
        i = int(np.searchsorted(self.start, t, side="right")) - 1
        return float(self.force[i]) if i >= 0 and t < self.start[i] + self.duration else 0.0


def check(impulse, interval, duration) -> Tuple[float, Tuple[float, float], float]:
    """The push settings as floats; ValueError naming a bad one and what is allowed."""
    if isinstance(impulse, bool) or not isinstance(impulse, (int, float)) or not math.isfinite(impulse) \
            or not 0.0 <= impulse <= MAX_PUSH:
        raise ValueError(f"TaskConfig.push={impulse!r} must be an impulse in [0, {MAX_PUSH:g}] N s (0: no pushes)")
    try:
        low, high = (float(v) for v in interval)
    except (TypeError, ValueError):
        raise ValueError(f"TaskConfig.push_interval={interval!r} must be two numbers (min, max) of seconds") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
        raise ValueError(f"TaskConfig.push_interval={interval!r} must be (min, max) seconds with 0 < min <= max")
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) \
            or not 0.0 < duration <= 1.0:
        raise ValueError(f"TaskConfig.push_duration={duration!r} must be in (0, 1] s")
    return float(impulse), (low, high), float(duration)
