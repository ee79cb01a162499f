"""TorchRL environments for the Laelaps suite.

TorchRL's `DMControlWrapper` only accepts `dm_control.rl.control.Environment` (its `_check_kwargs` is an isinstance
check) and seeds `task._random`, which a composer task does not have (docs/sources.md, "dm_control / MuJoCo /
TorchRL behaviour we rely on").
`ComposerWrapper` overrides both and adds the task's per-step metrics (`env.task.metrics`) as a `"metrics"`
sub-tensordict, so energies, distances and cost of transport reach the logs.

`make_env` adds the transforms the agent needs:
  * the IMU observables (each float64 (10, 3)) flattened time-major and concatenated in eq. (11) order into one
    float32 `"observation"` (90,) -- the same vector as `laelaps_dmc.env.observations.flatten_observation`;
  * `DoubleToFloat` (reward and action become float32);
  * `ActionScaling`: the policy's `"action"` lives in [-1, 1]^12 and is mapped affinely onto the physical bounds
    (x0, y0, a per leg, metres) before the composer env sees it (`physical_action` does the same in numpy); with
    an action prior, `PriorActionScaling` maps 0 onto the prior instead (piecewise affine, `action_prior.py`);
  * `InitTracker`, `StepCounter` and `RewardSum` (`"episode_reward"`).

Episode ends: a fall returns discount 0 -> `terminated`; the time limit and the goal return discount 1 ->
`truncated` (SAC bootstraps through truncations).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import torch
from dm_control import composer
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import (ActionScaling, CatTensors, Compose, DoubleToFloat, EnvBase, FlattenObservation, InitTracker,
                          RewardSum, StepCounter, TransformedEnv)
from torchrl.envs.libs.dm_control import DMControlWrapper

from laelaps_dmc.learning import action_prior
from laelaps_dmc.env import observations as obs_lib
from laelaps_dmc.env import suite

#: Key of the metrics sub-tensordict (one float32 scalar per entry of `task.metrics`).
METRICS_KEY = "metrics"
#: Keys of the flat observation and of the episode return (RewardSum).
OBSERVATION_KEY = "observation"
EPISODE_REWARD_KEY = "episode_reward"


def _inner_env(env):
    """The composer Environment under an optional pixels.Wrapper."""
    return env if isinstance(env, composer.Environment) else env._env  # pylint: disable=protected-access


class ComposerWrapper(DMControlWrapper):
    """`DMControlWrapper` for a `dm_control.composer.Environment`, with the task metrics as extra entries.

    Args:
      env: a composer Environment (e.g. from `laelaps_dmc.suite.load`), optionally under `pixels.Wrapper`.
      metrics: whether to add `task.metrics` under `"metrics"` (needs a task with a `metrics` mapping).
      **kwargs: `DMControlWrapper` arguments (`device`, `from_pixels`, `frame_skip`, ...).
    """

    def __init__(self, env=None, *, metrics: bool = True, metric_keys: Optional[Sequence[str]] = None, **kwargs):
        self._with_metrics = bool(metrics)
        self._metric_keys = ()
        self._fixed_metric_keys = None if metric_keys is None else tuple(metric_keys)  # NaN where the task has none
        super().__init__(env=env, **kwargs)

    def _check_kwargs(self, kwargs: dict):
        from dm_control.suite.wrappers import pixels
        env = kwargs.get("env")
        if env is None:
            raise TypeError("ComposerWrapper needs an environment: ComposerWrapper(env=...)")
        if not isinstance(env, (composer.Environment, pixels.Wrapper)):
            raise TypeError(f"expected a dm_control.composer.Environment, got {type(env).__name__}")
        if isinstance(env, pixels.Wrapper) and not isinstance(env._env, composer.Environment):  # pylint: disable=protected-access
            raise TypeError("the pixels.Wrapper must wrap a dm_control.composer.Environment")

    @property
    def composer_env(self) -> composer.Environment:
        return _inner_env(self._env)

    @property
    def metric_keys(self):
        return self._metric_keys

    def _make_specs(self, env) -> None:
        super()._make_specs(env)
        if not self._with_metrics:
            return
        task = self.composer_env.task
        metrics = getattr(task, "metrics", None)
        if metrics is None:
            raise ValueError(f"task {type(task).__name__} has no `metrics`; build ComposerWrapper(metrics=False)")
        if not metrics:  # before the first episode the mapping is empty: a reset fills it with the zero metrics
            self.composer_env.reset()
            metrics = task.metrics
        self._metric_keys = tuple(metrics) if self._fixed_metric_keys is None else self._fixed_metric_keys
        self.observation_spec[METRICS_KEY] = Composite(
            {k: Unbounded(shape=(), dtype=torch.float32, device=self.device) for k in self._metric_keys},
            shape=(), device=self.device)

    def _set_seed(self, seed: Optional[int]) -> None:
        if seed is None:
            return None
        # The np.random.RandomState that composer hands to every task / entity hook.
        self.composer_env.random_state.seed(int(seed) % (2**32))
        self.reset()

    def read_obs(self, observations):
        out = super().read_obs(dict(observations))
        if self._with_metrics:
            metrics = self.composer_env.task.metrics
            out[METRICS_KEY] = {k: torch.tensor(float(metrics.get(k, math.nan)), dtype=torch.float32)
                                for k in self._metric_keys}
        return out


#: Seed offset between the environments of an `EpisodeMixture` (a prime, so their streams never coincide).
MIXTURE_SEED_STRIDE = 7919


class EpisodeMixture(EnvBase):
    """Several `ComposerWrapper`s with the same specs as one environment that draws, at each reset, which of them the
    episode runs in (with probabilities `shares`, from its own seeded RandomState): a curriculum task's training
    with some episodes on a treadmill, an arena the curriculum's heightfield cannot be (`make_env`'s
    treadmill_share). `composer_env` is the current episode's; `_env` the first's (for the specs)."""

    def __init__(self, envs: Sequence[ComposerWrapper], shares: Sequence[float], seed: Optional[int] = None):
        if len(envs) != len(shares) or len(envs) < 2:
            raise ValueError(f"EpisodeMixture needs two or more envs and one share each, got {len(envs)} and "
                             f"{len(shares)}")
        shares = np.asarray(shares, dtype=np.float64)
        if np.any(shares < 0) or not math.isclose(float(shares.sum()), 1.0, rel_tol=1e-9):
            raise ValueError(f"shares={shares.tolist()} must be >= 0 and sum to 1")
        first = envs[0]
        for e in envs[1:]:
            for name in ("observation_spec", "action_spec", "reward_spec", "done_spec"):
                if getattr(e, name) != getattr(first, name):
                    raise ValueError(f"EpisodeMixture: the envs' {name}s differ")
        super().__init__(device=first.device, batch_size=first.batch_size)
        self._envs, self._shares = list(envs), shares
        self._random = np.random.RandomState(seed)
        self._current = 0
        self.observation_spec = first.observation_spec.clone()
        self.action_spec = first.action_spec.clone()
        self.reward_spec = first.reward_spec.clone()
        self.done_spec = first.done_spec.clone()

    @property
    def envs(self):
        return tuple(self._envs)

    @property
    def current(self) -> int:
        """The index of the current episode's env."""
        return self._current

    @property
    def composer_env(self) -> composer.Environment:
        return self._envs[self._current].composer_env

    @property
    def _env(self):
        return self._envs[0]._env  # pylint: disable=protected-access

    def _reset(self, tensordict=None, **kwargs):
        self._current = int(self._random.choice(len(self._envs), p=self._shares))
        return self._envs[self._current]._reset(tensordict, **kwargs)  # pylint: disable=protected-access

    def _step(self, tensordict):
        return self._envs[self._current]._step(tensordict)  # pylint: disable=protected-access

    def _set_seed(self, seed: Optional[int]) -> None:
        if seed is None:
            return None
        self._random = np.random.RandomState(int(seed) % (2**32))
        for i, e in enumerate(self._envs):
            e.set_seed(int(seed) + MIXTURE_SEED_STRIDE * i)  # each env its own stream; the first's is the seed itself
        return None


def observation_keys(env) -> tuple:
    """The dm_env observation keys that make up the flat observation (eq. 11 order) of a composer env."""
    return tuple(obs_lib.observation_keys(_inner_env(env).observation_spec()))


class PriorActionScaling(ActionScaling):
    """`ActionScaling` whose zero lands on an action prior: the piecewise-affine map of `laelaps_dmc.learning.action_prior`.

    The policy still acts in [-1, 1] and +-1 still reach the bounds `low`, `high`; only the map in between moves
    (`prior_map`: each side scaled to its bound, or both by the far side's range and clipped, `action_prior.scales`).
    The bounds are the task's, or a box inside them around the prior (a residual learner's,
    `action_prior.residual_box`): `low`, `high` then say where the agent's +-1 land.
    """

    def __init__(self, low, high, prior, prior_map: str = action_prior.PIECEWISE):
        low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
        prior = action_prior.check(prior, low, high)
        up, down = action_prior.scales(low, high, prior, prior_map)
        self.low, self.high = low, high  # float64, as the agent's box is recorded (policy.pt's action_low / high)
        super().__init__(loc=torch.as_tensor((high + low) / 2, dtype=torch.float32),
                         scale=torch.as_tensor((high - low) / 2, dtype=torch.float32))
        self.register_buffer("prior", torch.as_tensor(prior, dtype=torch.float32))
        self.register_buffer("scale_up", torch.as_tensor(up, dtype=torch.float32))
        self.register_buffer("scale_down", torch.as_tensor(down, dtype=torch.float32))
        self.register_buffer("action_low", torch.tensor(low, dtype=torch.float32))  # (copies: the spec's are read-only)
        self.register_buffer("action_high", torch.tensor(high, dtype=torch.float32))

    def _transform_leaf(self, leaf_spec):
        # The agent's box is [-1, 1] whatever the bounds: TorchRL maps the task's spec through loc and scale, which
        # for a residual box narrower than the task's would advertise more than [-1, 1] (and the actor's
        # TanhNormal would then span it).
        return Bounded(low=-1.0, high=1.0, shape=leaf_spec.shape, device=leaf_spec.device, dtype=leaf_spec.dtype)

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:  # policy [-1, 1] -> env [m]
        prior, up, down, low, high = (t.to(action.device) for t in (self.prior, self.scale_up, self.scale_down,
                                                                   self.action_low, self.action_high))
        # (the piecewise map stays in the box; the symmetric one is clipped at the near bound)
        return torch.minimum(torch.maximum(prior + action * torch.where(action >= 0, up, down), low), high)

    def _apply_transform(self, action: torch.Tensor) -> torch.Tensor:  # env [m] -> policy [-1, 1]
        prior, up, down = (t.to(action.device) for t in (self.prior, self.scale_up, self.scale_down))
        return ((action - prior) / torch.where(action >= prior, up, down)).clamp(-1.0, 1.0)


def transform_env(base_env: ComposerWrapper, prior=None, bounds=None,
                  prior_map: str = action_prior.PIECEWISE) -> TransformedEnv:
    """Adds the flat float32 `observation` (eq. 11 order), DoubleToFloat, the action scaling (onto the bounds, with
    `prior` as the zero when given; onto `bounds`, (lower, upper) inside the task's, instead when given: a residual
    learner's box around `prior`), InitTracker, StepCounter, RewardSum."""
    if bounds is not None and prior is None:
        raise ValueError("action bounds narrower than the task's need an action prior (the residual's zero)")
    physical = physical_action_bounds(base_env) if prior is not None else None
    if bounds is not None:
        bounds = tuple(np.asarray(b, np.float64).reshape(physical[0].shape) for b in bounds)
        if np.any(bounds[0] < physical[0]) or np.any(bounds[1] > physical[1]) or np.any(bounds[0] >= bounds[1]):
            raise ValueError(f"action bounds {[b.tolist() for b in bounds]} must lie within the task's "
                             f"{[b.tolist() for b in physical]}, each lower edge below its upper one")
    keys = observation_keys(base_env.composer_env)
    spec = base_env.observation_spec
    multi_dim = [k for k in keys if len(spec[k].shape) >= 2]
    transforms = []
    if multi_dim:
        transforms.append(FlattenObservation(first_dim=-2, last_dim=-1, in_keys=multi_dim, allow_positive_dim=False))
    transforms += [
        CatTensors(in_keys=list(keys), out_key=OBSERVATION_KEY, del_keys=True, sort=False),
        DoubleToFloat(),
        # The agent acts in [-1, 1]^12; the physical bounds differ per entry (0.1-0.2 m wide). SB3 (the paper's
        # library) also squashes to [-1, 1] and rescales, and its target entropy -dim(A) refers to that space:
        # in metres, even a uniform policy has entropy sum(log(high - low)) = -23.8 < -12, and alpha would grow
        # without bound.
        ActionScaling() if prior is None else PriorActionScaling(*(bounds or physical), prior, prior_map),
        InitTracker(),
        StepCounter(),
        RewardSum(),  # writes EPISODE_REWARD_KEY
    ]
    return TransformedEnv(base_env, Compose(*transforms))


def make_env(task_name: str = "trot_energy", seed: Optional[int] = None, *,
             task_kwargs: Optional[Mapping[str, Any]] = None,
             environment_kwargs: Optional[Mapping[str, Any]] = None, device="cpu", metrics: bool = True,
             action_prior=None, action_bounds=None, treadmill_share: float = 0.0,
             prior_map: str = "piecewise", **wrapper_kwargs) -> TransformedEnv:
    """A TorchRL env for `laelaps_dmc.suite` task `task_name` (module level, so worker processes can pickle it).

    Args:
      task_name: one of `suite.TASKS_BY_DOMAIN["laelaps"]` (ValueError otherwise).
      seed: seeds the composer env's RandomState (None: unseeded).
      task_kwargs, environment_kwargs: passed to `suite.load` (e.g. `{"time_limit": 5.0}` for short episodes).
      device: where the output tensordicts live (the physics stays on the CPU).
      metrics: add `task.metrics` under `"metrics"`.
      action_prior: None (the policy's zero is the middle of the bounds) or the physical action [m] it maps to.
      action_bounds: None (the policy's +-1 reach the task's bounds) or (lower, upper) within them around
        `action_prior`, where they land instead (a residual learner, `LearnerConfig.prior_box`).
      prior_map: how the agent's [-1, 1] maps around `action_prior` (`action_prior.PRIOR_MAPS`).
      treadmill_share: on a curriculum task (`suite.CURRICULUM_TASKS`), the share of episodes run on the changing
        treadmill instead (`suite.treadmill_companion`; an `EpisodeMixture`); 0: none.
      **wrapper_kwargs: more `ComposerWrapper` arguments (`from_pixels`, `render_kwargs`, ...).
    """
    task_kwargs = dict(task_kwargs or {})
    if seed is not None:
        task_kwargs.setdefault("random", int(seed) % (2**32))
    env = suite.load(suite.DOMAIN, task_name, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs)
    if not treadmill_share:
        return transform_env(ComposerWrapper(env=env, device=device, metrics=metrics, **wrapper_kwargs), action_prior,
                             action_bounds, prior_map)
    if not 0.0 < treadmill_share < 1.0:
        raise ValueError(f"treadmill_share={treadmill_share!r} must be in [0, 1)")
    name, kwargs = suite.treadmill_companion(task_name, task_kwargs)
    if seed is not None:
        kwargs["random"] = (int(seed) + MIXTURE_SEED_STRIDE) % (2**32)
    belt = suite.load(suite.DOMAIN, name, task_kwargs=kwargs, environment_kwargs=environment_kwargs)
    keys = None
    if metrics:  # the curriculum's keys; a treadmill episode's terrain metrics are NaN
        env.reset()
        keys = tuple(env.task.metrics)
    wrapped = [ComposerWrapper(env=e, device=device, metrics=metrics, metric_keys=keys, **wrapper_kwargs)
               for e in (env, belt)]
    mixture = EpisodeMixture(wrapped, [1.0 - treadmill_share, treadmill_share], seed=seed)
    return transform_env(mixture, action_prior, action_bounds, prior_map)


def physical_action_bounds(env):
    """(low, high) float64 numpy arrays of the composer env's action spec (metres), under all transforms."""
    inner = env
    while hasattr(inner, "base_env"):
        inner = inner.base_env
    spec = _inner_env(inner._env if isinstance(inner, ComposerWrapper) else inner).action_spec()  # pylint: disable=protected-access
    return np.asarray(spec.minimum, dtype=np.float64), np.asarray(spec.maximum, dtype=np.float64)


def agent_action_bounds(env: TransformedEnv):
    """(low, high) float64 arrays of where the agent's -1 and +1 land in `env` (a `make_env` env): the task's bounds,
    or a residual learner's narrower box (`make_env`'s `action_bounds`)."""
    transforms = env.transform if isinstance(env.transform, Compose) else [env.transform]
    for t in transforms:
        if isinstance(t, PriorActionScaling):
            return t.low.copy(), t.high.copy()
    return physical_action_bounds(env)


def physical_action(normalized, low, high, prior=None, prior_map: str = action_prior.PIECEWISE) -> np.ndarray:
    """Maps an action in [-1, 1] onto [low, high] (the inverse of the env's action scaling)."""
    return action_prior.to_physical(normalized, low, high, prior, prior_map)


def flat_observation_dim(env: TransformedEnv) -> int:
    return int(env.observation_spec[OBSERVATION_KEY].shape[-1])


def numpy_observation(td) -> np.ndarray:
    """The flat observation of a tensordict as numpy (for comparisons with `flatten_observation`)."""
    return td[OBSERVATION_KEY].detach().cpu().numpy()
