"""The reward variants of the paper's comparison (section 4) as small pure functions of one agent step.

Each function takes a `StepRecord` (what one agent step measured) and the `RewardWeights`, and returns
`(reward, channels)`: the reward and its named parts, which the task reports as `reward_<channel>` metrics. They
need no MuJoCo. `REWARDS` maps a name to its function; a task picks one by name (`TaskConfig.reward`).

All variants share the progress terms of eq. (8):
    rew_x = w_x |x_now - x_prev|                    (forward progress; the paper rewards |dx|, kept as published)
    rew_y = -w_y (|y_now| - |y_prev|)               (lateral drift)
and differ in the third term:
    energy_total      rew_en = -w_en E_tot / (max(dx_ep, 0) + eps)      eqs. (7), (9): the paper's reward
    energy_mechanical rew_en = -w_en E_act / (max(dx_ep, 0) + eps)      E_act only ("similar approaches")
    progress          none                                             eq. (8) alone: the no-energy baseline
    joint_accel       rew_acc = -w_acc int sum_i qddot_i^2 dt          the joint-acceleration penalty of the
                                                                       paper's refs [3], [8] (docs/sources.md)
    energy_cot        rew_en = -w_cot E_tot / (m g)                    beyond the paper: the step's energy priced
                                                                       as the CoT does (trot_cot, trot_cot_gains)
eq. (7) prices a joule by 1 / dx_ep, so the energy of the first steps, before the robot has moved, costs up to
dx_ep / eps = 80 times that of the last, and the episode's energy term is no function of its CoT. `energy_cot` sums
instead to -w_cot E_tot / (m g) over an episode: on an episode that covers distance d the return of the forward and
energy terms is w_x d - w_cot CoT d, linear in the CoT (with w_cot = w_x / 2, positive while CoT < 2).
A step that ends in a fall (or off the track) earns no progress reward: a robot thrown off a treadmill would
otherwise collect the belt's travel. With `w_fall` > 0 (beyond the paper; 0 by default) every variant also pays
    rew_fall = -w_fall                              on the step that ends in a fall or off the track
legged_gym's termination reward (`leggedrobotics/legged_gym`, `legged_gym/envs/base/legged_robot.py`,
`_reward_termination`: paid on a reset that is not a time-out, times its `termination` scale). The episode's end
already forfeits the value of the steps it would have run; w_fall prices a fall beyond that, where the rest of
the episode is worth little (near the goal, or where the energy term outweighs the progress).
With `w_torque_limit` > 0 (beyond the paper; 0 by default) every variant also pays
    rew_torque = -w_torque_limit int sum_i max(|tau_i| - soft_torque_limit tau_max,i, 0) dt
over the step's 8 actuated joints, legged_gym's `torque_limits` term (`_reward_torque_limits`: the torque beyond
a share of each motor's limit, summed over the joints, times its scale and dt), so that a learner sees the torque
limit it would otherwise trade for energy (issue 27: a gains learner raises the damping until a hip clips).
With `w_limit_hit` > 0 (beyond the paper; 0 by default) every variant also pays
    rew_limit_hit = -w_limit_hit [n_limit > 0]
where n_limit is the number of the step's 2 ms ticks after the first gait cycle at which an actuated joint's PV
torque sits at its limit (the task's count behind `torque_limit_share`): a fixed cost for a step that meets a limit
at all, however briefly. The liftoff clip is one tick per leg, whose excess over 0.9 of a hip's 70.21 N m for 2 ms
is at most 0.014 N m s, too little for `w_torque_limit`'s integral to outweigh the CoT it buys (issue 27), while a
torque just under the limit costs nothing. The cost is bounded (a price per tick was not: an exploring step with
most of its 250 ticks at a limit then cost a hundred times a step's reward, and the critics' TD error reached 300,
docs/results.md). Constraints as terminations (`torque_limit_termination`) end the episode on the same event
instead, which left an exploring learner no whole episode; this is their counterpart on the reward.
With `w_action_rate` > 0 (beyond the paper; 0 by default) every variant also pays
    rew_action_rate = -w_action_rate sum_j ((a_j - a_prev,j) / (upper_j - lower_j))^2
over the action's components, each change measured as a share of its box's width (so one weight prices a metre of
x0 and a N m/rad of gain alike), nothing on an episode's first step. legged_gym's `action_rate` term
(`_reward_action_rate`: the squared change of the actions between two policy steps, times its scale): a feedback
policy that acts often pays for the set-point jumps its changes make (issue 26: at a 0.1 s agent step the actor
chattered at the torque limits).

With `speed_cap` > 0 m/s (beyond the paper; 0 by default) the forward progress is rewarded up to that speed only:
    rew_x = w_x min(|dx|, speed_cap dt)             dt the agent step's duration
so a robot gains nothing by trotting faster than the cap and still pays the energy of it. This is the simplest form
of the velocity command legged_gym's robots track (`_reward_tracking_lin_vel`, a commanded speed rather than "as
far as you can"), and what a treadmill needs (issue 26: every terrain agent trotted 0.36-0.40 m/s on a belt that
averages 0.25 m/s and walked off the front of the deck, which its IMU cannot see).

To add a variant, write one function with this signature and add it to `REWARDS` (docs/extending.md).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Dict, Tuple


@dataclasses.dataclass(frozen=True)
class StepRecord:
    """What one agent step measured, in SI units.

    Attributes:
      e_act: mechanical actuation energy E_act of the step [J] (eq. 6).
      e_el: electrical (Joule) loss E_el of the step [J] (eq. 6).
      joint_accel_integral: integral of sum_i qddot_i^2 over the step's 8 actuated joints [rad^2/s^3].
      dx: forward progress of the trunk in the step, x_now - x_prev [m].
      abs_y_prev, abs_y_now: |y| of the trunk at the step's start and end [m].
      dx_ep: net forward progress since the episode start, x_now - x_start [m].
      failed: the step ends in a fall or off the track.
      torque_excess_integral: integral of sum_i max(|tau_i| - soft_torque_limit tau_max,i, 0) over the step's 8
        actuated joints [N m s] (the PV torques as applied, held over each 2 ms tick); 0 where no weight needs it.
      weight: the robot's weight m g [N] (the CoT's denominator per metre); 0 where no variant needs it.
      action_change_sq: sum_j ((a_j - a_prev,j) / (upper_j - lower_j))^2 over the agent's action components, the
        step's action change against the previous step's as shares of the action box (dimensionless); 0 on an
        episode's first step and where no weight needs it.
      duration: the agent step's duration [s]; 0 where no `speed_cap` needs it.
      limit_ticks: the step's 2 ms ticks after the first gait cycle at which an actuated joint's PV torque sits at
        its limit (the count behind `torque_limit_share`).
    """

    e_act: float = 0.0
    e_el: float = 0.0
    joint_accel_integral: float = 0.0
    dx: float = 0.0
    abs_y_prev: float = 0.0
    abs_y_now: float = 0.0
    dx_ep: float = 0.0
    failed: bool = False
    weight: float = 0.0
    torque_excess_integral: float = 0.0
    action_change_sq: float = 0.0
    duration: float = 0.0
    limit_ticks: int = 0

    @property
    def e_tot(self) -> float:
        """E_tot = E_act + E_el [J] (eq. 6)."""
        return self.e_act + self.e_el


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """The reward weights (paper section 3.2 and Table 2).

    Attributes:
      w_x: weight of the forward progress [1/m] (paper: 35).
      w_y: weight of the lateral drift [1/m] (paper: 15).
      w_en: weight of the energy term [m/J] (paper: 3e-4).
      w_acc: weight of the joint-acceleration penalty [s^3/rad^2] (2.5e-7, docs/sources.md).
      eps: keeps the energy term finite before the robot has moved, eps of eq. (7) [m] (0.05).
      w_cot: weight of `energy_cot`'s energy term [1/m] (17.5 = w_x / 2: beyond the paper, chosen so that a step's
        reward stays positive for a gait below CoT 2 and the 4 m episode's return is 35 (4 - 2 CoT)).
      w_fall: the cost of the step that ends in a fall or off the track [reward units] (beyond the paper; 0: no
        fall term and no `fall` channel).
      w_torque_limit: weight of the torque beyond `soft_torque_limit` of each motor's limit [1/(N m s)] (beyond the
        paper; 0: no such term and no `torque_limit` channel).
      soft_torque_limit: the share of each motor's torque limit above which `w_torque_limit` prices the torque
        (0.9, as the legged_gym-style configurations that use the term; 1 would price nothing, since the PV law
        saturates at the limit).
      w_action_rate: weight of the squared action change between agent steps, as shares of the action box
        [reward units] (beyond the paper; 0: no such term and no `action_rate` channel).
      w_limit_hit: the cost of a step in which a motor sat at its torque limit on a tick after the first gait cycle
        [reward units] (beyond the paper; 0: no such term and no `limit_hit` channel).
      speed_cap: the forward speed [m/s] above which a step's progress earns no more of rew_x (beyond the paper;
        0: no cap, eq. 8 as published).
    """

    w_x: float = 35.0
    w_y: float = 15.0
    w_en: float = 3e-4
    w_acc: float = 2.5e-7
    eps: float = 0.05
    w_cot: float = 17.5
    w_fall: float = 0.0
    w_torque_limit: float = 0.0
    soft_torque_limit: float = 0.9
    w_action_rate: float = 0.0
    w_limit_hit: float = 0.0
    speed_cap: float = 0.0

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"{field.name}={value!r} must be a finite weight >= 0")
        if self.eps <= 0:
            raise ValueError(f"eps={self.eps!r} must be > 0 m (it divides the energy term of eq. 7)")
        if not 0 < self.soft_torque_limit <= 1:
            raise ValueError(f"soft_torque_limit={self.soft_torque_limit!r} must be a share of the torque limit "
                             "in (0, 1]")


RewardFn = Callable[[StepRecord, RewardWeights], Tuple[float, Dict[str, float]]]


def progress_terms(step: StepRecord, w: RewardWeights) -> Dict[str, float]:
    """Eq. (8): {"x": rew_x, "y": rew_y}; rew_x is 0 on a step that ends in a failure, and with `speed_cap` > 0 it
    counts at most speed_cap * duration metres of the step's progress."""
    dx = abs(step.dx)
    if w.speed_cap > 0 and dx > 0:  # (a step that moved nothing has nothing to cap)
        if not step.duration > 0:
            raise ValueError(f"speed_cap={w.speed_cap!r} m/s needs the agent step's duration > 0 s in the step "
                             f"record, got {step.duration!r}")
        dx = min(dx, w.speed_cap * step.duration)
    return {"x": 0.0 if step.failed else w.w_x * dx,
            "y": -w.w_y * (step.abs_y_now - step.abs_y_prev)}


def penalty_terms(step: StepRecord, w: RewardWeights) -> Dict[str, float]:
    """The optional costs every variant pays (the module docstring), each present only where its weight is > 0:
    {"fall": -w_fall on the failing step, else 0; "torque_limit": -w_torque_limit * torque_excess_integral;
    "action_rate": -w_action_rate * action_change_sq; "limit_hit": -w_limit_hit if limit_ticks > 0, else 0}."""
    terms = {}
    if w.w_fall > 0:
        terms["fall"] = -w.w_fall if step.failed else 0.0
    if w.w_torque_limit > 0:
        terms["torque_limit"] = -w.w_torque_limit * step.torque_excess_integral
    if w.w_action_rate > 0:
        terms["action_rate"] = -w.w_action_rate * step.action_change_sq
    if w.w_limit_hit > 0:
        terms["limit_hit"] = -w.w_limit_hit if step.limit_ticks > 0 else 0.0
    return terms


def energy_per_distance(energy: float, step: StepRecord, w: RewardWeights) -> float:
    """Eq. (7): rew_en = -w_en E / (max(dx_ep, 0) + eps)."""
    return -w.w_en * energy / (max(step.dx_ep, 0.0) + w.eps)


def energy_per_weight(energy: float, step: StepRecord, w: RewardWeights) -> float:
    """rew_en = -w_cot E / (m g): the step's energy as the distance it would lift the robot [m], weighted."""
    if energy == 0.0:
        return 0.0
    if not step.weight > 0:
        raise ValueError(f"energy_cot needs the robot's weight m g > 0 N in the step record, got {step.weight!r}")
    return -w.w_cot * energy / step.weight


def _total(channels: Dict[str, float], step: StepRecord, w: RewardWeights) -> Tuple[float, Dict[str, float]]:
    channels = {**channels, **penalty_terms(step, w)}
    return sum(channels.values()), channels


def energy_total(step: StepRecord, w: RewardWeights):
    """The paper's reward, eq. (9): rew_x + rew_y + rew_en with E_tot = E_act + E_el."""
    return _total({**progress_terms(step, w), "energy": energy_per_distance(step.e_tot, step, w)}, step, w)


def energy_mechanical(step: StepRecord, w: RewardWeights):
    """Eq. (9) with the mechanical energy E_act alone in the energy term."""
    return _total({**progress_terms(step, w), "energy": energy_per_distance(step.e_act, step, w)}, step, w)


def progress(step: StepRecord, w: RewardWeights):
    """Eq. (8) alone: the paper's baseline without an energy term."""
    return _total(progress_terms(step, w), step, w)


def joint_accel(step: StepRecord, w: RewardWeights):
    """Eq. (8) plus the joint-acceleration penalty -w_acc int sum_i qddot_i^2 dt in place of the energy term."""
    return _total({**progress_terms(step, w), "joint_accel": -w.w_acc * step.joint_accel_integral}, step, w)


def energy_cot(step: StepRecord, w: RewardWeights):
    """Eq. (8) plus the step's energy priced as the CoT prices it, -w_cot E_tot / (m g) (beyond the paper)."""
    return _total({**progress_terms(step, w), "energy": energy_per_weight(step.e_tot, step, w)}, step, w)


#: Reward variants by name.
REWARDS: Dict[str, RewardFn] = {
    "energy_total": energy_total,
    "energy_mechanical": energy_mechanical,
    "progress": progress,
    "joint_accel": joint_accel,
    "energy_cot": energy_cot,
}


def get(name: str) -> RewardFn:
    """The reward function called `name`; ValueError listing the valid names otherwise."""
    try:
        return REWARDS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown reward {name!r}; valid rewards: {sorted(REWARDS)}") from None


def channels(name: str, weights: RewardWeights = RewardWeights()) -> Tuple[str, ...]:
    """The channel names of reward `name` under `weights` (from one call on an all-zero step: the functions are
    pure; a penalty weight > 0 adds its channel, `fall`, `torque_limit`, `action_rate` or `limit_hit`)."""
    return tuple(get(name)(StepRecord(), weights)[1])
