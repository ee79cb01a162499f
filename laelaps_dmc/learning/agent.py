"""SAC from TorchRL's own pieces, composed by small factories in the style of TorchRL's sota SAC example
(`sota-implementations/sac/utils.py` in the torchrl 0.15 wheel), without its hydra entry point.

  actor      MLP(obs -> 256 -> 256 -> 2 * 12, ReLU) -> NormalParamExtractor -> ProbabilisticActor(TanhNormal
             scaled to the action bounds)
  critics    2 x ValueOperator(MLP(obs + action -> 256 -> 256 -> 1, ReLU))   (SACLoss(num_qvalue_nets=2) vmaps them)
  loss       SACLoss (v2, no V net), automatic entropy coefficient, target critics updated by SoftUpdate(tau)
  replay     TensorDictReplayBuffer over LazyMemmapStorage (under the run's logdir) or LazyTensorStorage
  collector  Collector (one env, in process) or MultiSyncCollector (N env processes feeding one learner)
  optimisers Adam for actor, critics and log-alpha

Hyper-parameter defaults and their sources: BUILD_NOTES.md, "Training".
"""

from __future__ import annotations

import functools
import math
from typing import Callable, Optional, Sequence

import torch
from tensordict.nn import InteractionType, TensorDictModule
from tensordict.nn.distributions import NormalParamExtractor
from torch import nn, optim
from torchrl.collectors import Collector, MultiAsyncCollector, MultiSyncCollector
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import MLP, BatchRenorm1d, ProbabilisticActor, ValueOperator
from torchrl.modules.distributions import TanhNormal
from torchrl.objectives import CrossQLoss, SoftUpdate
from torchrl.objectives.sac import SACLoss

from laelaps_dmc.learning.policy import ACTIVATIONS
from laelaps_dmc.learning.torchrl_env import OBSERVATION_KEY

#: NormalParamExtractor settings of the actor (TorchRL sota SAC defaults); policy.py only needs the loc half.
SCALE_MAPPING = "biased_softplus_1.0"
SCALE_LB = 1e-4

#: The privileged state of an asymmetric critic (`laelaps_dmc.env.privileged`), when the task provides it.
PRIVILEGED_KEY = "privileged_state"
#: Keys a transition keeps in the replay buffer (everything SACLoss reads); metrics etc. go to the logs only.
REPLAY_KEYS = (OBSERVATION_KEY, "action", ("next", OBSERVATION_KEY), ("next", "reward"), ("next", "done"),
               ("next", "terminated"), ("next", "truncated"))
#: Also stored when the task has them: the critic's privileged state now and next.
OPTIONAL_REPLAY_KEYS = (PRIVILEGED_KEY, ("next", PRIVILEGED_KEY))


def _activation(name: str):
    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; choose from {sorted(ACTIVATIONS)}") from None


def make_actor_net(obs_dim: int, action_dim: int, hidden_sizes: Sequence[int] = (256, 256),
                   activation: str = "relu", device="cpu") -> MLP:
    """The actor's MLP: obs -> hidden -> 2 * action_dim (loc, pre-softplus scale)."""
    return MLP(in_features=obs_dim, out_features=2 * action_dim, num_cells=list(hidden_sizes),
               activation_class=_activation(activation), device=device)


def make_actor(obs_dim: int, action_spec, hidden_sizes: Sequence[int] = (256, 256), activation: str = "relu",
               device="cpu") -> ProbabilisticActor:
    """ProbabilisticActor with a TanhNormal scaled to the action bounds of `action_spec` (unbatched Bounded)."""
    action_spec = action_spec.to(device)
    net = nn.Sequential(make_actor_net(obs_dim, action_spec.shape[-1], hidden_sizes, activation, device),
                        NormalParamExtractor(scale_mapping=SCALE_MAPPING, scale_lb=SCALE_LB))
    module = TensorDictModule(net, in_keys=[OBSERVATION_KEY], out_keys=["loc", "scale"])
    return ProbabilisticActor(
        module=module, spec=action_spec, in_keys=["loc", "scale"], distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high, "tanh_loc": False},
        default_interaction_type=InteractionType.RANDOM, return_log_prob=False)


def make_qvalue(obs_dim: int, action_dim: int, hidden_sizes: Sequence[int] = (256, 256), activation: str = "relu",
                device="cpu", norm: Optional[str] = None, dropout: Optional[float] = None,
                batch_renorm_momentum: float = 0.01, batch_renorm_warmup: int = 10_000,
                privileged_dim: int = 0) -> ValueOperator:
    """Q(observation, action) -> state_action_value; the losses make `num_qvalue_nets` independent copies.

    privileged_dim > 0: an asymmetric critic, Q(observation, privileged_state, action), the privileged state of that
    size (`laelaps_dmc.env.privileged`) read beside the observation.

    Args:
      norm: None (SAC), "layer" (DroQ: Linear -> Dropout -> LayerNorm -> activation, Hiraoka et al. 2022) or
        "batch_renorm" (CrossQ: Linear -> BatchRenorm1d -> activation, Bhatt et al. 2024).
      dropout: dropout probability after each hidden Linear (DroQ), or None.
      batch_renorm_momentum, batch_renorm_warmup: BatchRenorm1d's running-statistics momentum and the steps before
        its renormalisation corrections switch on.
    """
    widths = list(hidden_sizes)
    if norm is None:
        norm_class, norm_kwargs = None, None
    elif norm == "layer":
        norm_class, norm_kwargs = nn.LayerNorm, [{"normalized_shape": w} for w in widths]
    elif norm == "batch_renorm":
        norm_class = BatchRenorm1d
        norm_kwargs = [{"num_features": w, "momentum": batch_renorm_momentum, "warmup_steps": batch_renorm_warmup}
                       for w in widths]
    else:
        raise ValueError(f"unknown critic norm {norm!r}; expected None, 'layer' or 'batch_renorm'")
    net = MLP(in_features=obs_dim + privileged_dim + action_dim, out_features=1, num_cells=widths,
              activation_class=_activation(activation), norm_class=norm_class, norm_kwargs=norm_kwargs,
              dropout=dropout, device=device)
    in_keys = ["action", OBSERVATION_KEY] + ([PRIVILEGED_KEY] if privileged_dim else [])
    return ValueOperator(module=net, in_keys=in_keys)


def make_agent(env, hidden_sizes: Sequence[int] = (256, 256), activation: str = "relu", device="cpu",
               critic_hidden_sizes: Optional[Sequence[int]] = None, **qvalue_kwargs):
    """(actor, qvalue) for a TorchRL env with a flat `observation` and a Bounded action spec.

    `critic_hidden_sizes` (default: `hidden_sizes`) and `qvalue_kwargs` (norm, dropout, ...) shape the critic only:
    the actor stays a plain MLP, so every learner's policy fits the policy.pt format.
    """
    obs_dim = int(env.observation_spec[OBSERVATION_KEY].shape[-1])
    action_spec = env.action_spec_unbatched if hasattr(env, "action_spec_unbatched") else env.action_spec
    actor = make_actor(obs_dim, action_spec, hidden_sizes, activation, device)
    # The critic reads the task's privileged state when the task provides it; the actor never does.
    privileged_dim = int(env.observation_spec[PRIVILEGED_KEY].shape[-1]) if PRIVILEGED_KEY in env.observation_spec \
        else 0
    qvalue = make_qvalue(obs_dim, action_spec.shape[-1], critic_hidden_sizes or hidden_sizes, activation, device,
                         privileged_dim=privileged_dim, **qvalue_kwargs)
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):  # a dry run checks keys and shapes
        td = env.fake_tensordict().expand(2).to(device)  # a batch of 2: BatchRenorm1d needs a batch dimension
        actor(td)
        qvalue.eval()  # no running-statistics update from the dry run
        qvalue(td)
        qvalue.train()
    return actor, qvalue


def make_loss(actor, qvalue, *, gamma: float = 0.99, tau: float = 0.005, alpha_init: float = 1.0,
              target_entropy="auto", num_qvalue_nets: int = 2, loss_function: str = "l2"):
    """SACLoss (v2: Q nets only, target Q nets) with automatic alpha, and its SoftUpdate target updater.

    `target_entropy="auto"` is -dim(action) (SB3's "auto" too). `loss_function="l2"` is SB3's MSE critic loss.
    """
    loss = SACLoss(actor_network=actor, qvalue_network=qvalue, num_qvalue_nets=num_qvalue_nets,
                   loss_function=loss_function, alpha_init=alpha_init, fixed_alpha=False,
                   target_entropy=target_entropy, delay_actor=False, delay_qvalue=True,
                   action_spec=actor.spec)
    loss.make_value_estimator(gamma=gamma)
    return loss, SoftUpdate(loss, tau=tau)


def make_crossq_loss(actor, qvalue, *, gamma: float = 0.99, alpha_init: float = 1.0, target_entropy="auto",
                     num_qvalue_nets: int = 2, loss_function: str = "l2") -> CrossQLoss:
    """CrossQLoss (Bhatt et al. 2024): no target networks; current and next state-actions share one critic pass."""
    loss = CrossQLoss(actor_network=actor, qvalue_network=qvalue, num_qvalue_nets=num_qvalue_nets,
                      loss_function=loss_function, alpha_init=alpha_init, fixed_alpha=False,
                      target_entropy=target_entropy, action_spec=actor.spec)
    loss.make_value_estimator(gamma=gamma)
    return loss


def make_optimizers(loss, lr: float = 3e-4, alpha_lr: Optional[float] = None, betas=(0.9, 0.999),
                    actor_lr: Optional[float] = None):
    """Adam for the actor, for the critics and for log(alpha) (SB3 uses the same lr for all three; `actor_lr` and
    `alpha_lr` override it for one of them)."""
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    critic_params = list(loss.qvalue_network_params.flatten_keys().values())
    return {"actor": optim.Adam(actor_params, lr=lr if actor_lr is None else actor_lr, betas=betas),
            "critic": optim.Adam(critic_params, lr=lr, betas=betas),
            "alpha": optim.Adam([loss.log_alpha], lr=lr if alpha_lr is None else alpha_lr, betas=betas)}


def make_replay_buffer(capacity: int = 100_000, batch_size: int = 256, scratch_dir: Optional[str] = None,
                       existing: bool = False) -> TensorDictReplayBuffer:
    """Uniform replay; memory-mapped under `scratch_dir` if given (so it need not fit in RAM twice).

    No prefetch threads: sampling stays in the learner's thread, so the torch RNG state in a checkpoint determines
    the samples after a resume. `existing=True` opens the files of an earlier run instead of failing on them.
    """
    if scratch_dir:
        storage = LazyMemmapStorage(capacity, scratch_dir=scratch_dir, existsok=existing, auto_cleanup=False)
    else:
        storage = LazyTensorStorage(capacity)
    return TensorDictReplayBuffer(storage=storage, batch_size=batch_size, pin_memory=False, prefetch=None)


def _ignore_stop_signals_in_worker(create_env_fn):
    """Builds the env in a collector worker that ignores SIGINT / SIGTERM: a Ctrl-C or a `kill` of the process group
    reaches the main process, which writes its checkpoint and shuts the workers down; a worker dying on the signal
    first would leave the main process waiting for it."""
    import multiprocessing
    import signal
    if multiprocessing.parent_process() is not None:  # only in a child process, never in the learner's
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return create_env_fn()


def make_collector(create_env_fn: Callable, policy, *, num_workers: int = 1, frames_per_batch: int = 10,
                   init_random_frames: int = 100, total_frames: int = -1, seed: Optional[int] = None,
                   device="cpu", asynchronous: bool = False):
    """The one collector factory.

    * `Collector`: one env in this process, collection and learning alternate (the paper's SB3 loop);
    * `MultiSyncCollector`: `num_workers` env processes step together; each batch holds all workers' steps;
    * `MultiAsyncCollector` (`asynchronous`): the workers keep collecting while the learner updates, so both cores
      are busy; each batch comes from one worker and the policy may lag by a batch.

    Worker processes read the policy weights through an atomic shared-memory scheme: each keeps a private copy that
    `collector.update_policy_weights_()` replaces whole, so no policy call reads a mix of two weight versions.

    Args:
      create_env_fn: a picklable zero-argument env factory (e.g. a `functools.partial` of `make_env`).
      policy: the exploration policy (the actor).
      num_workers: environment processes (>= 1; with `asynchronous` even one worker runs in its own process).
      frames_per_batch: environment steps per batch (all workers together); must be a multiple of num_workers.
      init_random_frames: environment steps (all workers together) with uniformly random actions.
      total_frames: -1 for an endless iterator (the training loop stops it).
    """
    if num_workers < 1:
        raise ValueError(f"num_workers={num_workers} must be >= 1")
    if frames_per_batch < num_workers or frames_per_batch % num_workers:
        raise ValueError(f"frames_per_batch={frames_per_batch} must be a positive multiple of "
                         f"num_workers={num_workers}")
    if num_workers == 1 and not asynchronous:
        collector = Collector(create_env_fn(), policy, frames_per_batch=frames_per_batch, total_frames=total_frames,
                              init_random_frames=init_random_frames or None, device=device, env_device="cpu",
                              storing_device="cpu")
    else:
        from torchrl.weight_update import SharedMemWeightSyncScheme
        # Each worker counts its own frames, so split the random frames between them.
        per_worker_random = math.ceil(init_random_frames / num_workers) if init_random_frames else None
        worker_fn = functools.partial(_ignore_stop_signals_in_worker, create_env_fn)
        cls, extra = (MultiAsyncCollector, {}) if asynchronous else (MultiSyncCollector, {"cat_results": "stack"})
        collector = cls([worker_fn] * num_workers, policy, frames_per_batch=frames_per_batch,
                        total_frames=total_frames, init_random_frames=per_worker_random, device=device,
                        env_device="cpu", storing_device="cpu",
                        weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)}, **extra)
    if seed is not None:
        collector.set_seed(seed)
    return collector


def env_factory(task_name: str, seed: Optional[int] = None, **kwargs) -> Callable:
    """A picklable zero-argument factory of `laelaps_dmc.learning.torchrl_env.make_env` for the collector workers."""
    from laelaps_dmc.learning.torchrl_env import make_env
    return functools.partial(make_env, task_name, seed, **kwargs)
