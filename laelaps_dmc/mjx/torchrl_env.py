"""TorchRL over the batched MJX backend: `MJXTrotEnv` (batch size [N]) and `make_mjx_collector`.

A drop-in for the MuJoCo path's `torchrl_env.make_env` under the training loop (`laelaps_dmc.train`):

  * "observation": float32 (N, 90), the eq. (11) vector in `observations.IMU_KEYS` order, time-major;
  * "action": float32 (N, 12) in [-1, 1], mapped onto the eq. (10) bounds as `ActionScaling` /
    `PriorActionScaling` do (`action_prior.to_physical`; `action_prior` None is the box's middle);
  * "reward" (N, 1) float32; "done", "terminated" (a fall), "truncated" (goal or time limit) (N, 1) bool;
  * "metrics": one float32 (N,) entry per key of the task's `Trot.metric_keys` (the schema of
    `laelaps_dmc.env.metrics`, then the reward channels);
  * `make_mjx_env` adds `InitTracker`, `StepCounter` and `RewardSum` ("episode_reward"), as `transform_env` does.

Resets are per environment: TorchRL's "_reset" mask (the collector's auto-reset of the done environments) resets
those and leaves the others' physics, counters, history and random keys as they were.

The learner, the evaluation env and policy.pt stay those of the MuJoCo path: the policy sees the same observation
and action spaces, so a policy trained on MJX batches is evaluated on the reference physics.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import Compose, EnvBase, InitTracker, RewardSum, StepCounter, TransformedEnv

from laelaps_dmc.control.controller import ACTION_LOWER, ACTION_UPPER
from laelaps_dmc.learning import action_prior as action_prior_lib
from laelaps_dmc.learning.torchrl_env import METRICS_KEY, OBSERVATION_KEY
from laelaps_dmc.mjx import backend as mjx_lib

#: environment_kwargs the MJX env understands (the rest of `LaelapsEnvironment`'s do not apply to it).
ENVIRONMENT_KWARGS = ("time_limit", "fast_path")


class MJXTrotEnv(EnvBase):
    """N trotting Laelaps on the MJX backend as one TorchRL env of batch size [N].

    Args:
      task_name: one of `laelaps_dmc.mjx.backend.SUPPORTED_TASKS`.
      num_envs: N.
      seed: PRNG seed of the initial yaws (environment i uses fold_in(seed, i)).
      task_kwargs: suite task arguments (TaskConfig fields, drivetrain / ankle_preload / total_mass).
      environment_kwargs: `time_limit` [s] overrides the episode length as in `suite.load`.
      action_prior: None or the physical action [m] that the policy's 0 maps to.
      float64: float64 physics (`jax_enable_x64`, process-wide); None: `BatchedTrot`'s default (float64 on the CPU,
        float32 on a GPU).
      device: torch device of the tensordicts; the JAX arrays live on JAX's default device.
    """

    def __init__(self, task_name: str = "trot_energy", num_envs: int = 1, seed: int = 0, *,
                 task_kwargs: Optional[Mapping[str, Any]] = None,
                 environment_kwargs: Optional[Mapping[str, Any]] = None, action_prior=None, float64: Optional[bool] = None,
                 device="cpu"):
        environment_kwargs = dict(environment_kwargs or {})
        unknown = sorted(set(environment_kwargs) - set(ENVIRONMENT_KWARGS))
        if unknown:
            raise ValueError(f"environment_kwargs {unknown} do not apply to the MJX backend (it understands "
                             f"{list(ENVIRONMENT_KWARGS)})")
        self.trot = mjx_lib.BatchedTrot(task_name, num_envs, seed, task_kwargs=task_kwargs, float64=float64)
        if "time_limit" in environment_kwargs:
            steps = mjx_lib.time_limit_steps(self.trot.config, environment_kwargs["time_limit"])
            self.trot.params = self.trot.params._replace(max_steps=self.trot.params.max_steps * 0 + steps)
        n = self.trot.num_envs
        super().__init__(batch_size=torch.Size([n]), device=device)
        self.task_name = task_name
        self.metric_keys = self.trot.metric_keys
        self._low = np.asarray(ACTION_LOWER, np.float64)
        self._high = np.asarray(ACTION_UPPER, np.float64)
        self._prior = None if action_prior is None else action_prior_lib.check(action_prior, self._low, self._high)
        dim = self.trot.observation_dim
        self.observation_spec = Composite(
            {OBSERVATION_KEY: Unbounded(shape=(n, dim), dtype=torch.float32, device=self.device),
             METRICS_KEY: Composite({k: Unbounded(shape=(n,), dtype=torch.float32, device=self.device)
                                     for k in self.metric_keys}, shape=(n,), device=self.device)},
            shape=(n,), device=self.device)
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(n, len(self._low)), dtype=torch.float32,
                                   device=self.device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=self.device)
        flag = lambda: Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(n,), device=self.device)
        self._observation = None
        self._metrics = None

    # --- conversions --------------------------------------------------------------------------------------------
    def _to_torch(self, x, dtype=torch.float32) -> torch.Tensor:
        if self.device.type == "cuda":  # zero-copy on the GPU
            return torch.from_dlpack(x).to(dtype)
        return torch.as_tensor(np.array(x), dtype=dtype, device=self.device)

    def _metrics_td(self, metrics) -> TensorDict:
        return TensorDict({k: self._to_torch(metrics[k]) for k in self.metric_keys}, batch_size=self.batch_size,
                          device=self.device)

    def physical_action(self, action: torch.Tensor) -> np.ndarray:
        """The eq. (10) action [m] (N, 12) of a normalised one in [-1, 1]."""
        u = np.clip(action.detach().to("cpu", torch.float64).numpy(), -1.0, 1.0)
        return action_prior_lib.to_physical(u, self._low, self._high, self._prior)

    # --- EnvBase ------------------------------------------------------------------------------------------------
    def _reset(self, tensordict: Optional[TensorDict] = None, **kwargs) -> TensorDict:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.batch_size).to("cpu").numpy()
        obs, metrics = self.trot.reset(mask)
        obs_t, metrics_td = self._to_torch(obs), self._metrics_td(metrics)
        if mask is not None and self._observation is not None and not mask.all():
            keep = torch.as_tensor(~mask, device=self.device)
            obs_t = torch.where(keep[:, None], self._observation, obs_t)
            metrics_td = TensorDict({k: torch.where(keep, self._metrics[k], v) for k, v in metrics_td.items()},
                                    batch_size=self.batch_size, device=self.device)
        self._observation, self._metrics = obs_t, metrics_td
        false = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        return TensorDict({OBSERVATION_KEY: obs_t, METRICS_KEY: metrics_td, "done": false.clone(),
                           "terminated": false.clone(), "truncated": false.clone()}, batch_size=self.batch_size,
                          device=self.device)

    def _step(self, tensordict: TensorDict) -> TensorDict:
        out = self.trot.step(self.physical_action(tensordict.get("action")))
        obs_t, metrics_td = self._to_torch(out["observation"]), self._metrics_td(out["metrics"])
        self._observation, self._metrics = obs_t, metrics_td
        terminated = self._to_torch(out["terminated"], torch.bool).reshape(*self.batch_size, 1)
        truncated = self._to_torch(out["truncated"], torch.bool).reshape(*self.batch_size, 1)
        return TensorDict({OBSERVATION_KEY: obs_t, METRICS_KEY: metrics_td,
                           "reward": self._to_torch(out["reward"]).reshape(*self.batch_size, 1),
                           "done": terminated | truncated, "terminated": terminated, "truncated": truncated},
                          batch_size=self.batch_size, device=self.device)

    def _set_seed(self, seed: Optional[int]):
        if seed is not None:
            self.trot.seed(int(seed) % (2**32))
            self._observation = None
        return seed


def make_mjx_env(task_name: str = "trot_energy", num_envs: int = 1, seed: Optional[int] = 0, **kwargs) -> TransformedEnv:
    """`MJXTrotEnv` with `InitTracker`, `StepCounter` and `RewardSum` (the keys the training loop reads)."""
    env = MJXTrotEnv(task_name, num_envs, 0 if seed is None else int(seed), **kwargs)
    return TransformedEnv(env, Compose(InitTracker(), StepCounter(), RewardSum()))


def make_mjx_collector(task_name: str, policy, *, num_envs: int, frames_per_batch: int,
                       init_random_frames: int = 0, total_frames: int = -1, seed: Optional[int] = None,
                       device="cpu", task_kwargs: Optional[Mapping[str, Any]] = None,
                       environment_kwargs: Optional[Mapping[str, Any]] = None, action_prior=None,
                       float64: Optional[bool] = None):
    """The MJX counterpart of `agent.make_collector`: one `Collector` over an `MJXTrotEnv` of `num_envs`
    environments; each batch is (num_envs, frames_per_batch / num_envs) transitions (the training loop flattens
    it). `init_random_frames` counts all environments together, as in `agent.make_collector`.
    """
    from torchrl.collectors import Collector
    if num_envs < 1 or frames_per_batch < num_envs or frames_per_batch % num_envs:
        raise ValueError(f"frames_per_batch={frames_per_batch} must be a positive multiple of num_envs={num_envs}")
    env = make_mjx_env(task_name, num_envs, seed, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs,
                       action_prior=action_prior, float64=float64, device="cpu")
    collector = Collector(env, policy, frames_per_batch=frames_per_batch, total_frames=total_frames,
                          init_random_frames=init_random_frames or None, device=device, env_device="cpu",
                          storing_device="cpu")
    if seed is not None:
        collector.set_seed(seed)
    return collector
