"""The learner's and the run's typed configuration: frozen dataclasses with one documented field per setting.

  * `LearnerConfig` - the learner's hyper-parameters (SAC, the paper's settings by default);
  * `RunConfig`     - one training run: task, seed, budget, workers, evaluation, checkpoints, device, and the
                      learner's configuration; the task's settings are `task_kwargs` (`laelaps_dmc.env.config`).

`config.json` of a training run is `RunConfig.to_dict()`; `--resume` compares the saved and the requested
configuration field by field (`differences`). CLI flags map onto these fields in one place (`laelaps_dmc.train`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Mapping, Optional, Tuple

from laelaps_dmc.env.config import _finite_positive, field_docs  # noqa: F401  (field_docs: one place for both)
from laelaps_dmc.learning.action_prior import PRIOR_MAPS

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



@dataclasses.dataclass(frozen=True)
class LearnerConfig:
    """The learner's hyper-parameters (SAC; paper section 3 and Stable Baselines 3's defaults, BUILD_NOTES.md)."""

    algo: str = "sac"
    """Learning algorithm (`laelaps_dmc.learning.learners.LEARNERS`)."""
    buffer_size: int = 100_000
    """Replay buffer capacity [transitions] (paper)."""
    batch_size: int = 256
    """Minibatch size (paper)."""
    lr: float = 3e-4
    """Adam learning rate of actor, critics and entropy coefficient (paper)."""
    actor_lr: float = 0.0
    """The actor's own Adam learning rate; 0: lr (the paper's one rate). Below lr the policy moves slower than the
    critics fit it (CleanRL's SAC: policy_lr 3e-4 against q_lr 1e-3), so a learner started at a good gait follows a
    fitted Q rather than its first noisy estimates."""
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
    gait), tuned (the repository's agents/tuned_gait/gait.json; on a gains task, 16 numbers,
    agents/tuned_gait_gains/gait.json) or a gait JSON file with "action"; a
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
    prior_map: str = "piecewise"
    """With an action prior, how the agent's [-1, 1] maps onto the action around it: piecewise (each side scaled to
    its bound, so u = 0 is the prior and +-1 the bounds) or symmetric (both sides scaled by the far side's range and
    clipped at the bounds, so a change of u moves the action as far either way and a prior in a corner of the box is
    not at tanh's saturation; `action_prior.PRIOR_MAPS`). policy.pt and the ONNX export record it."""
    prior_box: float = 0.0
    """With an action prior: the agent's action box narrowed to the prior +- this share of each entry's range
    (clipped to the task's bounds; `action_prior.residual_box`), so the policy learns a bounded residual on the prior
    gait and its first updates cannot throw it off the trot. policy.pt records the narrowed box, so the policy acts
    within it on any task. 0: the whole box (the paper's)."""

    def __post_init__(self):
        object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))
        object.__setattr__(self, "critic_hidden_sizes", tuple(int(h) for h in self.critic_hidden_sizes))
        if self.critic_hidden_sizes and min(self.critic_hidden_sizes) < 1:
            raise ValueError(f"critic_hidden_sizes={list(self.critic_hidden_sizes)} must be positive integers")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout={self.dropout!r} must lie in [0, 1)")
        if not (isinstance(self.actor_lr, (int, float)) and math.isfinite(self.actor_lr) and self.actor_lr >= 0):
            raise ValueError(f"actor_lr={self.actor_lr!r} must be a finite learning rate >= 0 (0: lr)")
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
        if not (isinstance(self.prior_box, (int, float)) and math.isfinite(self.prior_box)
                and 0.0 <= self.prior_box <= 1.0):
            raise ValueError(f"prior_box={self.prior_box!r} must be a share of each action entry's range in [0, 1] "
                             "(0: the whole box)")
        if self.prior_map not in PRIOR_MAPS:
            raise ValueError(f"prior_map={self.prior_map!r} must be one of {', '.join(PRIOR_MAPS)}")
        if self.prior_map != PRIOR_MAPS[0] and self.action_prior == "box":
            raise ValueError(f"prior_map={self.prior_map!r} maps the agent's action around an action prior; "
                             "action_prior='box' has none (give nominal, tuned or a gait JSON file)")
        if self.prior_box and self.action_prior == "box":
            raise ValueError(f"prior_box={self.prior_box} narrows the action box around an action prior; "
                             "action_prior='box' has none (give nominal, tuned or a gait JSON file)")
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
    program of num_envs robots on JAX's default device, `laelaps_dmc.mjx.backend`; the paper's four level-ground tasks;
    evaluation stays on MuJoCo)."""
    train_physics_timestep: float = 0.0
    """MuJoCo step of the training environments [s] (0: the task's own, the paper's 0.2 ms). A coarser step makes an
    agent step cheaper (0.4 ms: 1.79x; BUILD_NOTES.md, "A coarser physics step for training?"); every evaluation,
    best_policy.pt's choice and the shipped numbers stay at the task's step, and the end of the run writes the
    transfer gap (transfer_gap.json: the final actor at both steps). pv_timestep must be a whole multiple of it."""
    treadmill_share: float = 0.0
    """On a terrain curriculum task (terrain_trot_energy, terrain_trot_cot): the share of training and evaluation
    episodes run on the changing treadmill (belt 0.25 +- 0.10 m/s, the robustness benchmark's) instead, an arena the
    curriculum's heightfield cannot be (`torchrl_env.EpisodeMixture`); 0: none."""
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
    keep_best_max_yaw: float = 0.0
    """With keep_best return or cost_of_transport, keep only an evaluation whose mean max |yaw| is at most this
    [rad] (0: no bound; issue 27's agents must hold |yaw| <= 0.1)."""
    torque_limit_termination: float = 0.0
    """On the training environments only, the probability that a step with a motor at its torque limit (after the
    first gait cycle) ends the episode as terminated: task argument `torque_limit_termination`, constraints as
    terminations (CaT). The evaluations keep the task's own episodes (0: off)."""
    torque_limit_termination_start: int = 0
    """The agent step from which `torque_limit_termination` acts (0: from the start). Until then the training
    environments run without it; at this step the collector is rebuilt with it on: the learner first finds a trot
    under the plain reward, then unlearns its torque-limit hits (issue 27: CaT from step 0 ends the exploring
    learner's episodes after 5-8 steps, too short to reach a goal)."""
    keep_best_no_torque_limit: bool = False
    """With keep_best return or cost_of_transport, keep only an evaluation in which no motor sat at its torque limit
    after the first gait cycle (`torque_limit_share` 0 in every episode; issue 27's agents must not hit a limit)."""
    keep_eval_actors: bool = False
    """Also write every evaluation's actor, with that evaluation, to eval_actors/step_<step>.pt (a policy file each,
    ~0.4 MB for 256x256), so that the actor to ship can be chosen afterwards on episodes no evaluation used
    (`benchmarks/select_actor.py`) rather than by the noise of eval_episodes episodes."""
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
        for name in ("eval_every_seconds", "max_train_seconds", "train_physics_timestep"):
            if not math.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be a finite number of seconds >= 0")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend={self.backend!r}; valid backends: {list(BACKENDS)}")
        if not (isinstance(self.treadmill_share, (int, float)) and 0.0 <= self.treadmill_share < 1.0):
            raise ValueError(f"treadmill_share={self.treadmill_share!r} must be a share in [0, 1)")
        if self.backend == "mjx" and self.treadmill_share:
            raise ValueError(f"treadmill_share={self.treadmill_share} needs backend='mujoco' (MJX runs the level-ground "
                             "tasks)")
        if self.backend == "mjx" and self.train_physics_timestep:
            raise ValueError(f"train_physics_timestep={self.train_physics_timestep} needs backend='mujoco': the MJX "
                             "model keeps assets/scene.xml's step")
        if self.backend == "mjx" and (self.frames_per_batch % self.num_envs or self.num_workers != 1
                                      or self.async_collection):
            raise ValueError(f"backend='mjx' batches num_envs={self.num_envs} robots in one process: frames_per_batch "
                             f"({self.frames_per_batch}) must be a multiple of it, with num_workers=1 and no "
                             "async_collection")
        if self.keep_best not in KEEP_BEST:
            raise ValueError(f"keep_best={self.keep_best!r}; valid values: {list(KEEP_BEST)}")
        if not (isinstance(self.keep_best_max_yaw, (int, float)) and math.isfinite(self.keep_best_max_yaw)
                and self.keep_best_max_yaw >= 0):
            raise ValueError(f"keep_best_max_yaw={self.keep_best_max_yaw!r} must be a yaw bound >= 0 rad (0: none)")
        if not (isinstance(self.torque_limit_termination, (int, float))
                and 0.0 <= self.torque_limit_termination <= 1.0):
            raise ValueError(f"torque_limit_termination={self.torque_limit_termination!r} must be a probability in "
                             "[0, 1] (0: off)")
        if isinstance(self.torque_limit_termination_start, bool) \
                or not isinstance(self.torque_limit_termination_start, int) or self.torque_limit_termination_start < 0:
            raise ValueError(f"torque_limit_termination_start={self.torque_limit_termination_start!r} must be an "
                             "agent step >= 0 (0: from the start)")
        if self.torque_limit_termination_start and not self.torque_limit_termination:
            raise ValueError(f"torque_limit_termination_start={self.torque_limit_termination_start} needs "
                             "torque_limit_termination > 0 (the probability that starts acting then)")
        if "torque_limit_termination" in self.task_kwargs:  # the evaluations would end their episodes too
            raise ValueError("task_kwargs torque_limit_termination: set the run's torque_limit_termination "
                             "(--torque_limit_termination), which acts on the training environments only")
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
#: gait (prior_weight 0.4). The reward-variant campaign ran it before prior_weight was part of it (prior_weight 0): those
#: runs' config.json files say so, and their agents' READMEs give the flag.
#: "default": what `python -m laelaps_dmc.train` runs when --preset is not given: sample_efficient for 12000 agent
#: steps, evaluated every 1000 on 5 episodes, keeping in best_policy.pt the lowest-CoT actor that reached every goal:
#: benchmarks/prior_weight.sh's trial, whose three seeds ended at CoT 0.84-0.90 with every goal reached in 17-21 min
#: of training on one core (docs/results.md, "After the campaign"; the shipped agents/trot_energy is its seed 1).
PRESETS: Dict[str, Dict[str, Any]] = {
    "paper": {},
    "sample_efficient": {"algo": "sac", "action_prior": "tuned", "actor_init_scale": 0.01, "actor_init_std": 0.1,
                         "actor_warmup_updates": 2000, "alpha_init": 0.1, "prior_weight": 0.4},
}
PRESETS["default"] = {**PRESETS["sample_efficient"], "total_steps": 12_000, "eval_every": 1000, "eval_episodes": 5,
                      "keep_best": "cost_of_transport"}
#: "from_scratch": the winner of the from-scratch race (`benchmarks/sample_efficiency.py --from_scratch`, its
#: `sac_same_cot`; BUILD_NOTES.md, "From scratch"): the paper's SAC from a random actor with no action prior and no
#: prior term, acting one (x0, y0, a) for all four legs (task argument leg_groups "same"), an entropy target of -3
#: nats per action dimension, on trot_cot (eq. 8 plus the energy priced as the CoT prices it; eq. 9's energy term is
#: 0.3 % of the return, docs/results.md), for one hour of training with 5 evaluation episodes every 5 minutes and the
#: lowest-CoT actor that reached every goal kept. With --task the same recipe trains on another reward (the issue-25
#: comparison of the paper's variants).
PRESETS["from_scratch"] = {"task": "trot_cot", "task_kwargs": {"leg_groups": "same"}, "target_entropy": -9.0,
                           "keep_best": "cost_of_transport", "total_steps": 10_000_000, "max_train_seconds": 3600.0,
                           "eval_every": 0, "eval_every_seconds": 300.0, "eval_episodes": 5}
#: The preset of a train command line without --preset (`laelaps_dmc.training.flags`); --preset paper (or an empty
#: --preset=) is the paper's SAC, the dataclass defaults.
DEFAULT_PRESET = "default"

LEARNER_FIELDS = tuple(f.name for f in dataclasses.fields(LearnerConfig))
RUN_FIELDS = tuple(f.name for f in dataclasses.fields(RunConfig) if f.name != "learner")
#: Fields that define what a run learns: on --resume a different value is an error (the rest may change).
IDENTITY_FIELDS = ("task", "seed", "task_kwargs", "environment_kwargs",
                   "train_physics_timestep", "treadmill_share", "torque_limit_termination",
                   "torque_limit_termination_start") + LEARNER_FIELDS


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
