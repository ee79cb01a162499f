"""The task's typed configuration: `TaskConfig`, a frozen dataclass with one documented field per setting (the
suite's task_kwargs), serialised as plain JSON. The learner's and the run's configurations are in
`laelaps_dmc.learning.config`; `laelaps_dmc.config` gathers all three for users.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Mapping, Optional, Tuple

from laelaps_dmc.env import pushes, rewards, scene
from laelaps_dmc.control.controller import DEFAULT_KP, DEFAULT_KV, GAIN_LOWER, GAIN_UPPER, leg_groups
from laelaps_dmc.control.planner import TrotPlanner
from laelaps_dmc.env import randomization as randomization_lib
from laelaps_dmc.env.randomization import DomainRandomization

def _finite_positive(owner: str, name: str, value) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{owner}.{name}={value!r} must be a finite number > 0")


def _whole_ratio(name_a: str, a: float, name_b: str, b: float) -> int:
    ratio = a / b
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise ValueError(f"{name_a}={a} s must be a whole multiple of {name_b}={b} s")
    return int(round(ratio))


def _pair(name: str, value) -> Tuple[float, float]:
    values = (value, value) if isinstance(value, (int, float)) else tuple(value)
    if len(values) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
        raise ValueError(f"{name}={value!r} must be a finite number or a (hip, knee) pair")
    return float(values[0]), float(values[1])


def _gain_upper(value, name: str = "gain_upper") -> Tuple[float, float, float, float]:
    try:
        values = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        values = ()
    ok = len(values) == 4 and all(math.isfinite(v) and lo < v <= hi
                                  for v, lo, hi in zip(values, GAIN_LOWER, GAIN_UPPER))
    if not ok or isinstance(value, (str, bytes)):
        raise ValueError(f"{name}={value!r} must be 4 numbers (hip Kp, hip Kv, knee Kp, knee Kv), each above "
                         f"{GAIN_LOWER.tolist()} and at most {GAIN_UPPER.tolist()} (controller.GAIN_LOWER / _UPPER)")
    return values


#: TaskConfig fields given as flat keyword arguments (their own fields) in `from_kwargs` / `to_kwargs`.
_NESTED = ("weights", "gait", "randomization")


#: Half-widths of the uniform IMU noise at imu_noise = 1, per observable: legged_gym's `noise_scales` for the base
#: linear velocity, the angular velocity and the projected gravity (LeggedRobotCfg.noise, leggedrobotics/legged_gym,
#: legged_gym/envs/base/legged_robot_config.py; 0.05 of the unit gravity vector is ~0.05 rad of tilt, used here for
#: roll, pitch and yaw). No source gives the noise of Laelaps II's own IMU: these are the field's training levels.
IMU_NOISE = {"imu_velocity": 0.1, "imu_gyro": 0.2, "imu_rpy": 0.05}


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """Everything that defines a trotting task except the arena and the robot."""

    reward: str = "energy_total"
    """Reward variant, a name in `laelaps_dmc.env.rewards.REWARDS`."""
    weights: rewards.RewardWeights = rewards.RewardWeights()
    """Reward weights w_x, w_y, w_en, w_acc and eps (eqs. 7-9); flat keyword arguments in `from_kwargs`."""
    gait: TrotPlanner = TrotPlanner()
    """Planner settings T_sw, T_st [s], b [m], dir_leg (eqs. 3-5); flat keyword arguments in `from_kwargs`."""
    goal_distance: float = 4.0
    """Net forward distance that ends the episode as a success [m] (paper section 4: 4 m)."""
    time_limit: float = 30.0
    """Episode length [s]; reaching it ends the episode as a truncation (discount 1)."""
    physics_timestep: float = dataclasses.field(default_factory=scene.timestep)
    """MuJoCo step [s]: assets/scene.xml's timestep (0.2 ms, the paper's 5 kHz)."""
    pv_timestep: float = 0.002
    """Period of the planner and the PV joint controllers [s] (500 Hz)."""
    control_timestep: float = 0.5
    """Agent step [s] (2 Hz: one action at every touchdown / liftoff, T_sw = T_st = 0.5 s)."""
    observation_period: float = 0.05
    """IMU sampling period of the observation history [s] (eq. 11: 10 frames over the last 0.5 s)."""
    history: int = 10
    """Frames in the IMU history (eq. 11)."""
    kp: Tuple[float, float] = DEFAULT_KP
    """PV stiffness (hip, knee) [N m/rad]."""
    kv: Tuple[float, float] = DEFAULT_KV
    """PV damping (hip, knee) [N m s/rad]."""
    step_progress: bool = False
    """Adds the gait phase t mod T_step / T_step to the observations (off in the paper)."""
    observe_last_action: bool = False
    """Adds the last agent action to the observations, each entry as a share of its box, 2 (a - mid) / (upper -
    lower) in [-1, 1], zeros before the first step (legged_gym's `last_actions`; off in the paper): what the robot
    itself commanded, so a policy priced for its action changes (`weights.w_action_rate`) sees what it changes from."""
    init_yaw_noise: float = 0.02
    """Half-width of the uniform initial yaw [rad]."""
    init_perturbation: float = 0.0
    """Standard deviation of a small Gaussian perturbation of the initial state: the trunk height [m] and the yaw
    [rad] (0: off, the paper's start). The evaluation protocol uses it to sample the chaotic branches that a
    last-bit difference between machines would pick (`laelaps_dmc.evaluate`, "replicates")."""
    init_perturbation_seed: int = 0
    """Seed of the perturbation's own random stream, apart from the episode's seed, so that replicates of one seed
    keep its initial yaw and goal and differ only by the perturbation."""
    imu_noise: float = 0.0
    """Uniform noise on the IMU observation at this multiple of legged_gym's scales (`IMU_NOISE`: velocity 0.1 m/s,
    gyro 0.2 rad/s, roll-pitch-yaw 0.05 rad at 1; 0: none, the paper's). Drawn per sample from the episode's random
    state."""
    privileged_state: bool = False
    """Adds the observable `privileged_state` (`laelaps_dmc.env.privileged.FIELDS`: exact velocity, contacts, terrain,
    randomisation factors, push, belt speed) for an asymmetric critic; the policy's observation stays eq. (11)."""
    push: float = 0.0
    """Impulse of each lateral push on the trunk [N s] (0: none; `laelaps_dmc.env.pushes`)."""
    push_interval: Tuple[float, float] = (2.0, 4.0)
    """Range of the gap before each push [s], drawn uniformly per push."""
    push_duration: float = 0.1
    """How long each push's constant force acts [s] (force = push / push_duration)."""
    fall_height: float = 0.30
    """The episode fails when the trunk is lower than this above the local ground [m]."""
    fall_angle: float = 0.6
    """The episode fails when |roll| or |pitch| (relative to the surface's incline) exceeds this [rad]."""
    action_blend: float = 0.0
    """How long a new action takes over from the last one at an agent step's start [s] (0: at once, the paper's).
    Over it the toe targets and the PV gains move from the last action's to the new one's along a smoothstep, so
    the set-points stay continuous: a jump of Delta q is a torque step Kp Delta q, which the drives' torque limit
    clips (`laelaps_dmc.control.controller.TrotController`). A constant action is unaffected. A whole number of
    PV periods, at most the agent step."""
    leg_groups: str = "leg"
    """Which legs share one (x0, y0, a) of the action (`controller.LEG_GROUPS`): "leg", eq. (10)'s 12 numbers, one
    triple per leg; "diagonal", one per trot pair (6 numbers); "same", one for all legs (3). A grouped action is
    expanded to eq. (10)'s before the planner (`Trot.validate_action`); on a gains task the 4 gains follow it."""
    gains_in_action: bool = False
    """The action also sets the PV gains (the paper's future work): after the gait's numbers, (Kp, Kv) of the hips
    and of the knees [N m/rad, N m s/rad] within `controller.GAIN_LOWER` / `gain_upper`, 16 numbers with one
    (x0, y0, a) per leg. The `*_gains` tasks set it; on any other task (a slope, rough ground, the treadmill, the
    terrain curriculum) it puts the gains into that task's action, so a gains policy runs anywhere the gait does."""
    gain_upper: Optional[Tuple[float, float, float, float]] = None
    """Upper edges of the gains in a gains task's action: (Kp, Kv) of the hips, then of the knees [N m/rad,
    N m s/rad], each above `controller.GAIN_LOWER`'s and at most `controller.GAIN_UPPER`'s (None: the controller's
    box). A physical bound on what the learner may command, e.g. a hip Kv under which the hips never meet their
    torque limit at liftoff (BUILD_NOTES, "Where the hips hit their limit"). Only with gains_in_action."""
    swing_gain_upper: Optional[Tuple[float, float, float, float]] = None
    """With `phase_gains`: upper edges of the swing set alone, as `gain_upper` orders them (None: `gain_upper`'s).
    The hips meet their torque limit at liftoff where the swing's hip Kv times the planner's velocity step there
    exceeds it, while the stance's damping is where the CoT is bought (BUILD_NOTES, "Where the hips hit their limit":
    never at Kv 45, at 55 already), so a learner may keep a stiff stance under a swing bound. Only with phase_gains."""
    phase_gains: bool = False
    """On a gains task: the action carries two sets of the four PV gains, the first for a leg in stance (eq. 5),
    the second for a leg in swing (eq. 4), each within the gain box (gain scheduling by the planner's phase; a
    swing's damping multiplies the velocity step at liftoff, where the hips meet their torque limit: BUILD_NOTES,
    "Where the hips hit their limit"). False: one set in both phases. Only with gains_in_action."""
    torque_limit_termination: float = 0.0
    """Probability that an agent step in which a motor sat at its torque limit after the first gait cycle ends the
    episode, terminated (discount 0) but not fallen: constraints as terminations (CaT; Chane-Sane et al., "CaT:
    Constraints as Terminations for Legged Locomotion Learning", IROS 2024, arXiv:2403.18765), with the violation
    0 or 1 (the PV law clips or not), so the probability is CaT's p_max. A training device (the learner's
    `RunConfig.torque_limit_termination` sets it on the training environments only); 0: off, the paper's."""
    randomization: DomainRandomization = DomainRandomization()
    """Per-episode domain randomisation fractions (off by default); flat `randomize_*` keyword arguments in
    `from_kwargs` (`laelaps_dmc.env.randomization`)."""

    def __post_init__(self):
        rewards.get(self.reward)
        if not isinstance(self.randomization, DomainRandomization):
            raise ValueError(f"TaskConfig.randomization must be a DomainRandomization, got "
                             f"{type(self.randomization).__name__}")
        if not isinstance(self.weights, rewards.RewardWeights):
            raise ValueError(f"TaskConfig.weights must be a RewardWeights, got {type(self.weights).__name__}")
        if not isinstance(self.gait, TrotPlanner):
            raise ValueError(f"TaskConfig.gait must be a TrotPlanner, got {type(self.gait).__name__}")
        for name in ("goal_distance", "time_limit", "physics_timestep", "pv_timestep", "control_timestep",
                     "observation_period", "fall_height", "fall_angle"):
            _finite_positive("TaskConfig", name, getattr(self, name))
        if not isinstance(self.init_yaw_noise, (int, float)) or not math.isfinite(self.init_yaw_noise) \
                or self.init_yaw_noise < 0:
            raise ValueError(f"TaskConfig.init_yaw_noise={self.init_yaw_noise!r} must be a finite angle >= 0 rad")
        if not isinstance(self.init_perturbation, (int, float)) or not math.isfinite(self.init_perturbation) \
                or not 0 <= self.init_perturbation <= 1e-3:
            raise ValueError(f"TaskConfig.init_perturbation={self.init_perturbation!r} must be a finite standard "
                             "deviation in [0, 1e-3] (m and rad): a perturbation, not a new start")
        if isinstance(self.init_perturbation_seed, bool) or not isinstance(self.init_perturbation_seed, int) \
                or self.init_perturbation_seed < 0:
            raise ValueError(f"TaskConfig.init_perturbation_seed={self.init_perturbation_seed!r} must be an "
                             "integer >= 0")
        if isinstance(self.history, bool) or int(self.history) != self.history or self.history < 1:
            raise ValueError(f"TaskConfig.history={self.history!r} must be a positive integer number of frames")
        if isinstance(self.imu_noise, bool) or not isinstance(self.imu_noise, (int, float)) \
                or not math.isfinite(self.imu_noise) or not 0.0 <= self.imu_noise <= 10.0:
            raise ValueError(f"TaskConfig.imu_noise={self.imu_noise!r} must be a multiple in [0, 10] of the noise "
                             "scales (0: no noise)")
        push, interval, duration = pushes.check(self.push, self.push_interval, self.push_duration)
        object.__setattr__(self, "push", push)
        object.__setattr__(self, "push_interval", interval)
        object.__setattr__(self, "push_duration", duration)
        object.__setattr__(self, "kp", _pair("kp", self.kp))
        object.__setattr__(self, "kv", _pair("kv", self.kv))
        object.__setattr__(self, "history", int(self.history))
        if isinstance(self.action_blend, bool) or not isinstance(self.action_blend, (int, float)) \
                or not math.isfinite(self.action_blend) or not 0.0 <= self.action_blend <= self.control_timestep:
            raise ValueError(f"TaskConfig.action_blend={self.action_blend!r} must be a duration in [0, "
                             f"control_timestep={self.control_timestep}] s (0: a new action acts at once)")
        if self.action_blend:
            _whole_ratio("action_blend", self.action_blend, "pv_timestep", self.pv_timestep)
        leg_groups(self.leg_groups)
        if self.gain_upper is not None:
            object.__setattr__(self, "gain_upper", _gain_upper(self.gain_upper))
        if not isinstance(self.phase_gains, bool):
            raise ValueError(f"TaskConfig.phase_gains={self.phase_gains!r} must be true or false")
        if self.swing_gain_upper is not None:
            object.__setattr__(self, "swing_gain_upper", _gain_upper(self.swing_gain_upper, "swing_gain_upper"))
            if not self.phase_gains:
                raise ValueError(f"swing_gain_upper={list(self.swing_gain_upper)} bounds the swing set of phase_gains "
                                 "(a second set of gains for a leg in swing); set phase_gains true")
        if not isinstance(self.gains_in_action, bool):
            raise ValueError(f"TaskConfig.gains_in_action={self.gains_in_action!r} must be true or false")
        if not self.gains_in_action:
            if self.gain_upper is not None:
                raise ValueError(f"gain_upper={list(self.gain_upper)} bounds the gains of an action that carries them "
                                 "(a *_gains task, or gains_in_action true); this action has no gains")
            if self.phase_gains:
                raise ValueError("phase_gains=True puts swing-phase gains into an action that carries the gains (a "
                                 "*_gains task, or gains_in_action true); this action has no gains")
        if isinstance(self.torque_limit_termination, bool) \
                or not isinstance(self.torque_limit_termination, (int, float)) \
                or not 0.0 <= self.torque_limit_termination <= 1.0:
            raise ValueError(f"TaskConfig.torque_limit_termination={self.torque_limit_termination!r} must be a "
                             "probability in [0, 1] (0: off)")
        if self.observation_substeps % self.substeps_per_tick:
            raise ValueError(f"observation_period={self.observation_period} s must be a multiple of "
                             f"pv_timestep={self.pv_timestep} s so samples fall on control ticks")
        if self.ticks_per_step % 2:
            raise ValueError(f"control_timestep / pv_timestep = {self.ticks_per_step} must be even for "
                             "Simpson's 1/3 rule over the agent step")

    # --- derived rates ---------------------------------------------------------------------------------------------
    @property
    def substeps_per_tick(self) -> int:
        """Physics steps per PV tick (10)."""
        return _whole_ratio("pv_timestep", self.pv_timestep, "physics_timestep", self.physics_timestep)

    @property
    def ticks_per_step(self) -> int:
        """PV ticks per agent step (250)."""
        return _whole_ratio("control_timestep", self.control_timestep, "pv_timestep", self.pv_timestep)

    @property
    def blend_ticks(self) -> int:
        """PV ticks over which a new action takes over (`action_blend` / `pv_timestep`; 0: at once)."""
        return int(round(self.action_blend / self.pv_timestep))

    @property
    def steady_tick(self) -> int:
        """The first PV tick (0-based) after the episode's first gait cycle T_step (eq. 3; tick 500 with the paper's
        1 s and 2 ms): from it on a tick at a torque limit counts in `torque_limit_share`, since the settling from
        the standing start saturates the motors of every gait."""
        return int(round(self.gait.T_step / self.pv_timestep))

    @property
    def observation_substeps(self) -> int:
        """Physics steps between IMU samples (250)."""
        return _whole_ratio("observation_period", self.observation_period, "physics_timestep",
                            self.physics_timestep)

    # --- construction from flat keyword arguments (suite.load task_kwargs) -------------------------------------------
    @classmethod
    def from_kwargs(cls, **kwargs) -> "TaskConfig":
        """A config from flat names: the fields, plus w_x/w_y/w_en/w_acc/eps, T_sw/T_st/b/dir_leg and randomize_*.

        Raises ValueError naming an unknown argument and listing the valid ones.
        """
        weight_names = [f.name for f in dataclasses.fields(rewards.RewardWeights)]
        gait_names = [f.name for f in dataclasses.fields(TrotPlanner)]
        randomize_names = list(randomization_lib.KWARGS)
        own = [f.name for f in dataclasses.fields(cls) if f.name not in _NESTED]
        valid = own + weight_names + gait_names + randomize_names
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise ValueError(f"unknown task arguments {unknown}; valid: {sorted(valid)}")
        weights = rewards.RewardWeights(**{k: kwargs.pop(k) for k in weight_names if k in kwargs})
        gait = TrotPlanner(**{k: kwargs.pop(k) for k in gait_names if k in kwargs})
        randomization = DomainRandomization.from_kwargs(kwargs)
        return cls(weights=weights, gait=gait, randomization=randomization, **kwargs)

    def to_kwargs(self) -> Dict[str, Any]:
        """The flat keyword arguments that `from_kwargs` turns back into this config."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in _NESTED}
        out.update(dataclasses.asdict(self.weights))
        out.update(dataclasses.asdict(self.gait))
        out.update(self.randomization.to_kwargs())
        out["kp"], out["kv"] = list(self.kp), list(self.kv)
        out["push_interval"] = list(self.push_interval)
        if self.gain_upper is not None:
            out["gain_upper"] = list(self.gain_upper)
        if self.swing_gain_upper is not None:
            out["swing_gain_upper"] = list(self.swing_gain_upper)
        return out


def field_docs(cls) -> Dict[str, str]:
    """Each field's docstring (the string literal under it in the class body), for help texts: one place."""
    import ast
    import inspect
    import textwrap
    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    docs = {}
    for node, doc in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant) \
                and isinstance(doc.value.value, str):
            docs[node.target.id] = " ".join(doc.value.value.split())
    return docs
