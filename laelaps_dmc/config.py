"""Typed configuration: frozen dataclasses with one documented field per setting, serialised as plain JSON.

  * `TaskConfig`    - the task: reward and weights, rates, gait, PV gains, goal and termination (suite task_kwargs);
  * `LearnerConfig` - the learner's hyper-parameters (SAC, the paper's settings by default);
  * `RunConfig`     - one training run: task, seed, budget, workers, evaluation, checkpoints, device, and the other
                      two configurations.

`config.json` of a training run is `RunConfig.to_dict()`; `--resume` compares the saved and the requested
configuration field by field (`differences`). CLI flags map onto these fields in one place (`laelaps_dmc.train`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Mapping, Optional, Tuple

from laelaps_dmc import rewards, scene
from laelaps_dmc.controller import DEFAULT_KP, DEFAULT_KV
from laelaps_dmc.planner import TrotPlanner
from laelaps_dmc import randomization as randomization_lib
from laelaps_dmc.randomization import DomainRandomization

#: Physics backends of the training environments (RunConfig.backend).
BACKENDS = ("mujoco", "mjx")
#: What `best_policy.pt` keeps: the evaluation with the highest return, the lowest CoT of those that reach every
#: goal, or no best policy at all.
KEEP_BEST = ("return", "cost_of_transport", "none")
#: Version of the config.json layout (1: the flat dict written before the typed configurations).
CONFIG_VERSION = 2
#: Environment steps per collector batch with one worker / one robot (RunConfig.frames_per_batch).
FRAMES_PER_BATCH = 10


def default_frames_per_batch(backend: str, num_workers: int, num_envs: int) -> int:
    """frames_per_batch when none is given: the smallest multiple of num_workers (backend mujoco) or of num_envs
    (backend mjx) that is >= FRAMES_PER_BATCH, so 10 for one worker or robot, 12 for 4, 64 for 64."""
    group = int(num_envs) if backend == "mjx" else int(num_workers)
    group = max(group, 1)  # a bad count is RunConfig's error to report, not a division by zero here
    return -(-FRAMES_PER_BATCH // group) * group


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


#: TaskConfig fields given as flat keyword arguments (their own fields) in `from_kwargs` / `to_kwargs`.
_NESTED = ("weights", "gait", "randomization")


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """Everything that defines a trotting task except the arena and the robot."""

    reward: str = "energy_total"
    """Reward variant, a name in `laelaps_dmc.rewards.REWARDS`."""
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
    init_yaw_noise: float = 0.02
    """Half-width of the uniform initial yaw [rad]."""
    init_perturbation: float = 0.0
    """Standard deviation of a small Gaussian perturbation of the initial state: the trunk height [m] and the yaw
    [rad] (0: off, the paper's start). The evaluation protocol uses it to sample the chaotic branches that a
    last-bit difference between machines would pick (`laelaps_dmc.evaluate`, "replicates")."""
    init_perturbation_seed: int = 0
    """Seed of the perturbation's own random stream, apart from the episode's seed, so that replicates of one seed
    keep its initial yaw and goal and differ only by the perturbation."""
    fall_height: float = 0.30
    """The episode fails when the trunk is lower than this above the local ground [m]."""
    fall_angle: float = 0.6
    """The episode fails when |roll| or |pitch| (relative to the surface's incline) exceeds this [rad]."""
    randomization: DomainRandomization = DomainRandomization()
    """Per-episode domain randomisation fractions (off by default); flat `randomize_*` keyword arguments in
    `from_kwargs` (`laelaps_dmc.randomization`)."""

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
        object.__setattr__(self, "kp", _pair("kp", self.kp))
        object.__setattr__(self, "kv", _pair("kv", self.kv))
        object.__setattr__(self, "history", int(self.history))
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
        return out


@dataclasses.dataclass(frozen=True)
class LearnerConfig:
    """The learner's hyper-parameters (SAC; paper section 3 and Stable Baselines 3's defaults, BUILD_NOTES.md)."""

    algo: str = "sac"
    """Learning algorithm (`laelaps_dmc.learners.LEARNERS`)."""
    buffer_size: int = 100_000
    """Replay buffer capacity [transitions] (paper)."""
    batch_size: int = 256
    """Minibatch size (paper)."""
    lr: float = 3e-4
    """Adam learning rate of actor, critics and entropy coefficient (paper)."""
    gamma: float = 0.99
    """Discount (SB3 default)."""
    tau: float = 0.005
    """Soft target update coefficient (SB3 default)."""
    learning_starts: int = 100
    """Uniformly random steps before learning starts (SB3 default)."""
    utd_ratio: float = 1.0
    """Gradient steps per environment step (SB3: train_freq=1, gradient_steps=1)."""
    alpha_init: float = 1.0
    """Initial entropy coefficient (SB3 'auto' starts at 1.0)."""
    target_entropy: Optional[float] = None
    """Target entropy of the automatic entropy tuning; None: -dim(action), SB3's "auto" (-12 for eq. 10's action,
    -16 for trot_energy_gains)."""
    hidden_sizes: Tuple[int, ...] = (256, 256)
    """Hidden layer sizes of actor and critics (SB3 default)."""
    activation: str = "relu"
    """Hidden activation: relu, tanh or elu (SB3 default ReLU)."""
    critic_hidden_sizes: Tuple[int, ...] = ()
    """Hidden layer sizes of the critics; empty: the same as hidden_sizes."""
    dropout: float = 0.0
    """Dropout probability after each hidden layer of the critics (DroQ: 0.01); 0 for none."""
    policy_delay: int = 1
    """Critic updates per actor (and entropy) update (CrossQ: 3)."""
    adam_beta1: float = 0.9
    """Adam's first-moment decay for all optimisers (CrossQ: 0.5)."""
    batch_renorm_momentum: float = 0.01
    """Momentum of the critics' BatchRenorm1d running statistics (CrossQ)."""
    batch_renorm_warmup: int = 10_000
    """Critic updates before BatchRenorm1d's renormalisation corrections switch on (CrossQ)."""
    action_prior: str = "box"
    """Where the policy's zero output lands: box (the middle of the eq. 10 bounds), nominal (the task's nominal
    gait), tuned (the repository's agents/tuned_gait/gait.json) or a gait JSON file with "action"; a
    piecewise-affine map keeps the bounds."""
    actor_init_scale: float = 1.0
    """Factor on the actor's last-layer initial weights; below 1 its biases start at 0 too, so the untrained
    deterministic policy acts at the action prior (0.01: within ~1 % of the box of it). 1: PyTorch's default
    initialisation (the paper's SAC)."""
    actor_init_std: float = 0.0
    """With actor_init_scale < 1: the untrained policy's exploration std (pre-tanh, i.e. about the std of the
    normalised action near the prior), set through the last layer's scale biases; 0 keeps the extractor's 1.0, whose
    tanh(N(0, 1)) actions spread over most of the box."""
    actor_warmup_updates: int = 0
    """Critic-only gradient steps before the actor and the entropy coefficient start learning: the critics first
    learn the value of the (prior-centred) exploration policy, so the actor's first steps follow a fitted Q."""
    prior_weight: float = 0.0
    """Behaviour regularisation that holds the learner near the action prior (dimensionless): the actor's loss
    gains prior_weight * |E[Q(s, pi(s))]| * mean_i u_i(s)^2, where u = tanh(loc) is the deterministic normalised
    action (0 at the prior). This is TD3+BC (Fujimoto & Gu 2021) with the prior gait as the behaviour; their
    alpha = 2.5 is prior_weight = 0.4. Scaling by |Q| keeps the pull the same across reward weights and as the
    critics grow. 0: none (the paper's SAC)."""

    def __post_init__(self):
        object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))
        object.__setattr__(self, "critic_hidden_sizes", tuple(int(h) for h in self.critic_hidden_sizes))
        if self.critic_hidden_sizes and min(self.critic_hidden_sizes) < 1:
            raise ValueError(f"critic_hidden_sizes={list(self.critic_hidden_sizes)} must be positive integers")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout={self.dropout!r} must lie in [0, 1)")
        if int(self.policy_delay) != self.policy_delay or self.policy_delay < 1:
            raise ValueError(f"policy_delay={self.policy_delay!r} must be an integer >= 1")
        if not (isinstance(self.actor_init_scale, (int, float)) and math.isfinite(self.actor_init_scale)
                and self.actor_init_scale > 0):
            raise ValueError(f"actor_init_scale={self.actor_init_scale!r} must be a finite number > 0")
        if not (isinstance(self.actor_init_std, (int, float)) and math.isfinite(self.actor_init_std)
                and self.actor_init_std >= 0):
            raise ValueError(f"actor_init_std={self.actor_init_std!r} must be a finite std >= 0 (0: the default)")
        if self.actor_init_std and self.actor_init_scale == 1.0:
            raise ValueError(f"actor_init_std={self.actor_init_std!r} needs actor_init_scale < 1 (the initial std is "
                             "the last layer's scale bias, which only a shrunk last layer leaves in charge)")
        if int(self.actor_warmup_updates) != self.actor_warmup_updates or self.actor_warmup_updates < 0:
            raise ValueError(f"actor_warmup_updates={self.actor_warmup_updates!r} must be an integer >= 0")
        if not (isinstance(self.prior_weight, (int, float)) and math.isfinite(self.prior_weight)
                and self.prior_weight >= 0):
            raise ValueError(f"prior_weight={self.prior_weight!r} must be a finite number >= 0 (0: no prior term)")
        if not 0.0 <= self.adam_beta1 < 1.0:
            raise ValueError(f"adam_beta1={self.adam_beta1!r} must lie in [0, 1)")
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise ValueError(f"hidden_sizes={list(self.hidden_sizes)} must be positive integers")
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size={self.batch_size} exceeds buffer_size={self.buffer_size}")
        for name, low, high in (("gamma", 0.0, 1.0), ("tau", 0.0, 1.0)):
            value = getattr(self, name)
            if not low <= value <= high:
                raise ValueError(f"{name}={value!r} must lie in [{low}, {high}]")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """One training run."""

    task: str = "trot_energy"
    """Suite task name (`laelaps_dmc.suite`)."""
    seed: int = 0
    """Seed of torch, numpy, python and the environments."""
    total_steps: int = 20_000
    """Agent steps to train for, all workers together (one step is 0.5 s of simulated time)."""
    logdir: str = ""
    """Output directory (default runs/<task>_<algo>_seed<seed>)."""
    num_workers: int = 1
    """Environment processes feeding the one learner (> 1: MultiSyncCollector)."""
    frames_per_batch: int = FRAMES_PER_BATCH
    """Environment steps per collector batch; its gradient steps follow it. A multiple of num_workers (of num_envs
    with backend mjx); when the flag is not given, the smallest such multiple >= 10 (10 for one worker or robot)."""
    backend: str = "mujoco"
    """Physics of the training environments: mujoco (C MuJoCo, num_workers processes) or mjx (one batched MJX
    program of num_envs robots on JAX's default device, `laelaps_dmc.mjx`; the paper's four level-ground tasks;
    evaluation stays on MuJoCo)."""
    num_envs: int = 1
    """Robots per MJX batch (--backend mjx); frames_per_batch must be a multiple of it."""
    async_collection: bool = False
    """Collect in worker processes while the learner updates (both cores busy; the policy lags by a batch or two)
    instead of alternating collection and updates."""
    eval_every: int = 2000
    """Deterministic evaluation every this many steps (and at the end); 0 disables the periodic ones."""
    eval_episodes: int = 2
    """Episodes per evaluation: the same seeded episodes every time, so evaluations compare."""
    eval_every_seconds: float = 0.0
    """Also evaluate every this many seconds of training wall-clock (0: off), for learning curves against time."""
    max_train_seconds: float = 0.0
    """Stop like at total_steps once training has taken this many wall-clock seconds, summed over resumes and
    without the evaluations (0: no limit)."""
    preset: str = ""
    """The named preset (`config.PRESETS`) this run's defaults came from; empty: none."""
    checkpoint_every: int = 2000
    """checkpoint.pt and policy.pt every this many steps (and at the end)."""
    keep_best: str = "return"
    """Which evaluation's actor best_policy.pt keeps: return (the highest evaluation return, as SB3's EvalCallback),
    cost_of_transport (the lowest CoT among the evaluations in which every episode reached the goal) or none."""
    device: str = "cpu"
    """Torch device of the learner and the policy; the physics always runs on the CPU."""
    torch_threads: int = 0
    """torch.set_num_threads of the learner process (0: torch's default)."""
    progress: bool = True
    """Show the tqdm progress bar."""
    task_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """suite.load task_kwargs (TaskConfig fields, robot and arena arguments)."""
    environment_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """suite.load environment_kwargs."""
    learner: LearnerConfig = LearnerConfig()
    """The learner's hyper-parameters."""

    def __post_init__(self):
        for name in ("total_steps", "num_workers", "num_envs", "frames_per_batch", "eval_episodes",
                     "checkpoint_every"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r} must be an integer >= 1")
        for name in ("eval_every_seconds", "max_train_seconds"):
            if not math.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be a finite number of seconds >= 0")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend={self.backend!r}; valid backends: {list(BACKENDS)}")
        if self.backend == "mjx" and (self.frames_per_batch % self.num_envs or self.num_workers != 1
                                      or self.async_collection):
            raise ValueError(f"backend='mjx' batches num_envs={self.num_envs} robots in one process: frames_per_batch "
                             f"({self.frames_per_batch}) must be a multiple of it, with num_workers=1 and no "
                             "async_collection")
        if self.keep_best not in KEEP_BEST:
            raise ValueError(f"keep_best={self.keep_best!r}; valid values: {list(KEEP_BEST)}")
        if self.preset and self.preset not in PRESETS:
            raise ValueError(f"preset={self.preset!r}; valid presets: {sorted(PRESETS)}")
        if self.frames_per_batch % self.num_workers:
            raise ValueError(f"frames_per_batch={self.frames_per_batch} must be a multiple of "
                             f"num_workers={self.num_workers}")
        object.__setattr__(self, "task_kwargs", dict(self.task_kwargs))
        object.__setattr__(self, "environment_kwargs", dict(self.environment_kwargs))
        if not self.logdir:
            object.__setattr__(self, "logdir", f"runs/{self.task}_{self.learner.algo}_seed{self.seed}")

    # --- serialisation --------------------------------------------------------------------------------------------
    def to_dict(self) -> Dict[str, Any]:
        """Plain JSON data: {"config_version", run fields..., "learner": {...}}."""
        out = {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self) if f.name != "learner"}
        out["learner"] = {f.name: _plain(getattr(self.learner, f.name)) for f in dataclasses.fields(self.learner)}
        out["config_version"] = CONFIG_VERSION
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "RunConfig":
        """The inverse of `to_dict`; also reads the flat config.json of version 1 (before the typed configs)."""
        data = dict(data)
        version = int(data.pop("config_version", 1))
        if version > CONFIG_VERSION:
            raise ValueError(f"config version {version} is newer than this laelaps_dmc ({CONFIG_VERSION})")
        learner_names = {f.name for f in dataclasses.fields(LearnerConfig)}
        run_names = {f.name for f in dataclasses.fields(cls)} - {"learner"}
        learner = dict(data.pop("learner", {})) if version >= 2 else {}
        if version == 1:  # flat: learner fields beside the run fields
            learner.update({k: data[k] for k in learner_names if k in data})
        return cls(learner=LearnerConfig(**{k: v for k, v in learner.items() if k in learner_names}),
                   **{k: v for k, v in data.items() if k in run_names})

    def replace(self, **changes) -> "RunConfig":
        learner_changes = {k: changes.pop(k) for k in list(changes) if k in LEARNER_FIELDS}
        learner = dataclasses.replace(self.learner, **learner_changes) if learner_changes else self.learner
        return dataclasses.replace(self, learner=learner, **changes)


#: Named configurations: defaults for the fields a command line does not give (the explicit flags still win).
#: "paper": SAC with the paper's settings (the dataclass defaults).
#: "sample_efficient": the winner of benchmarks/sample_efficiency.py (its `sac_prior_held`; BUILD_NOTES.md, "Sample
#: efficiency"): the paper's SAC whose untrained policy acts the tuned gait (agents/tuned_gait) and explores near it,
#: with 2000 critic-only updates first, a lower initial entropy coefficient, and TD3+BC's term holding it near the
#: gait (prior_weight 0.4). Issue 12's campaign ran it before prior_weight was part of it (prior_weight 0): those
#: runs' config.json files say so, and their agents' READMEs give the flag.
PRESETS: Dict[str, Dict[str, Any]] = {
    "paper": {},
    "sample_efficient": {"algo": "sac", "action_prior": "tuned", "actor_init_scale": 0.01, "actor_init_std": 0.1,
                         "actor_warmup_updates": 2000, "alpha_init": 0.1, "prior_weight": 0.4},
}

LEARNER_FIELDS = tuple(f.name for f in dataclasses.fields(LearnerConfig))
RUN_FIELDS = tuple(f.name for f in dataclasses.fields(RunConfig) if f.name != "learner")
#: Fields that define what a run learns: on --resume a different value is an error (the rest may change).
IDENTITY_FIELDS = ("task", "seed", "task_kwargs", "environment_kwargs") + LEARNER_FIELDS


def _plain(value):
    if isinstance(value, tuple):
        return list(value)
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


def flat_fields(config: RunConfig) -> Dict[str, Any]:
    """Run and learner fields in one flat dict of plain values (the names of the train flags)."""
    out = {k: _plain(getattr(config, k)) for k in RUN_FIELDS}
    out.update({k: _plain(getattr(config.learner, k)) for k in LEARNER_FIELDS})
    return out


def differences(saved: RunConfig, requested: RunConfig, fields=None) -> List[Tuple[str, Any, Any]]:
    """(field, saved value, requested value) for each of `fields` (default: all) that differs."""
    a, b = flat_fields(saved), flat_fields(requested)
    return [(k, a[k], b[k]) for k in (fields or a) if a[k] != b[k]]


def load_run_config(data: Optional[Mapping[str, Any]]) -> Optional[RunConfig]:
    return None if data is None else RunConfig.from_dict(data)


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
