"""The reward registry in JAX: the twin of `laelaps_dmc.env.rewards`.

`Record` is `rewards.StepRecord` as arrays; `JAX_REWARDS` holds one function per `rewards.REWARDS` entry, and
`reward_by_index` picks the variant by an index that is data (`jax.lax.switch`), so every variant shares one
compilation of the agent step.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from laelaps_dmc.env import rewards
from laelaps_dmc.mjx._jax import jax, jnp

#: Reward variant -> index into `JAX_REWARD_NAMES` (the index is data, so all variants share one compilation).
JAX_REWARD_NAMES = tuple(rewards.REWARDS)


class Record(NamedTuple):
    """`rewards.StepRecord` as arrays (batched or not)."""

    e_act: Any
    e_el: Any
    joint_accel_integral: Any
    dx: Any
    abs_y_prev: Any
    abs_y_now: Any
    dx_ep: Any
    failed: Any
    weight: Any
    torque_excess_integral: Any
    action_change_sq: Any

    @property
    def e_tot(self):
        return self.e_act + self.e_el


def _progress_terms(r: Record, w):
    return {"x": jnp.where(r.failed, 0.0, w["w_x"] * jnp.abs(r.dx)), "y": -w["w_y"] * (r.abs_y_now - r.abs_y_prev)}


def _penalty_terms(r: Record, w):
    # Always computed (the weights are data here): each is 0 where its weight is 0, and `Trot.metric_keys` names it
    # only where the weight is > 0, as `rewards.penalty_terms` does.
    return {"fall": jnp.where(r.failed, -w["w_fall"], 0.0),
            "torque_limit": -w["w_torque_limit"] * r.torque_excess_integral,
            "action_rate": -w["w_action_rate"] * r.action_change_sq}


def _energy_per_distance(energy, r: Record, w):
    return -w["w_en"] * energy / (jnp.maximum(r.dx_ep, 0.0) + w["eps"])


def _total(channels, r: Record, w):
    channels = {**channels, **_penalty_terms(r, w)}
    return sum(channels.values()), channels


#: The JAX twin of each `rewards.REWARDS` entry: (record, weights dict) -> (reward, {channel: value}); a test checks
#: that every registry entry has one and that both agree.
JAX_REWARDS = {
    "energy_total": lambda r, w: _total({**_progress_terms(r, w), "energy": _energy_per_distance(r.e_tot, r, w)},
                                        r, w),
    "energy_mechanical": lambda r, w: _total({**_progress_terms(r, w),
                                              "energy": _energy_per_distance(r.e_act, r, w)}, r, w),
    "progress": lambda r, w: _total(_progress_terms(r, w), r, w),
    "joint_accel": lambda r, w: _total({**_progress_terms(r, w),
                                        "joint_accel": -w["w_acc"] * r.joint_accel_integral}, r, w),
    "energy_cot": lambda r, w: _total({**_progress_terms(r, w), "energy": -w["w_cot"] * r.e_tot / r.weight}, r, w),
}
#: Every channel of every variant (a variant leaves the others at 0).
# Weights that name every optional channel.
_EVERY_PENALTY = rewards.RewardWeights(w_fall=1.0, w_torque_limit=1.0, w_action_rate=1.0)
ALL_CHANNELS = tuple(dict.fromkeys(c for name in JAX_REWARD_NAMES for c in rewards.channels(name, _EVERY_PENALTY)))


def reward_by_index(index, record: Record, weights):
    """(reward, {channel: value} over `ALL_CHANNELS`) of variant `JAX_REWARD_NAMES[index]`; `index` is data."""
    def branch(fn):
        def run(r):
            reward, channels = fn(r, weights)
            zero = jnp.zeros_like(reward)
            return reward, {c: jnp.asarray(channels.get(c, zero), reward.dtype) for c in ALL_CHANNELS}
        return run
    missing = [n for n in JAX_REWARD_NAMES if n not in JAX_REWARDS]
    if missing:
        raise NotImplementedError(f"reward variants {missing} have no JAX twin in laelaps_dmc.mjx.rewards.JAX_REWARDS")
    return jax.lax.switch(index, [branch(JAX_REWARDS[n]) for n in JAX_REWARD_NAMES], record)
