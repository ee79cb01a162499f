"""`BatchedTrot`: N environments stepped together by one compiled MJX program, and its jitted entry points.

`_batched_step` and `_batched_reset` vmap `step.step_one` and `step.reset_one` over the batch; they are jitted once
per batch size and precision, since the task is data (`Params`) and only `Static` is a static argument.

Precision: MJX follows JAX's default dtype. With `jax_enable_x64` (`float64=True`) the MJX physics matches C MuJoCo
to ~1e-8 over 500 steps; in float32 the Newton solver cannot reach the scene's tolerance 1e-8 and runs all 100
iterations, and qvel differs by ~1e-3 after 500 steps (BUILD_NOTES.md, "MJX backend").
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import Any, Dict, Optional, Tuple

import mujoco
import numpy as np

from laelaps_dmc.env import metrics as metrics_lib, rewards, scene
from laelaps_dmc.mjx._jax import jax, jnp, mjx as _mjx
from laelaps_dmc.mjx.model import Params, build_model, task_params
from laelaps_dmc.mjx.observations import IMU_CHANNELS, flat_observation
from laelaps_dmc.mjx.rewards import JAX_REWARD_NAMES
from laelaps_dmc.mjx.step import reset_one, step_one, zero_metrics


def _LAPACK_DEADLOCK(version: str) -> bool:
    """jax 0.10.0-0.11.0 run batched CPU LAPACK kernels on XLA's intra-op pool and block on it: a batch-64 agent step
    hung here with every thread parked (gdb: `lapack_dpotrf_ffi` -> `ParallelBatchMap` -> `BlockingCounter::Wait`);
    jax 0.9.x has no such path and 0.11.1 compiles it out of open-source builds."""
    parts = tuple(int(p) for p in version.split(".")[:3] if p.isdigit())
    return (0, 10, 0) <= parts <= (0, 11, 0)


#: vmap axes of `Params`: shared by the batch, except the reward variant (one per environment).
_PARAMS_AXES = Params(**{f: None for f in Params._fields})._replace(reward_index=0)


@functools.partial(jax.jit, static_argnums=(2,))
def _batched_step(model, params, static, state, action):
    return jax.vmap(step_one, in_axes=(None, _PARAMS_AXES, None, 0, 0))(model, params, static, state, action)


@functools.partial(jax.jit, static_argnums=(2,))
def _batched_reset(template, params, static, state, mask):
    """Resets the environments where `mask` (N,) is True; the others keep their state, untouched."""
    keys = state.key
    fresh = jax.vmap(reset_one, in_axes=(None, None, None, 0))(template, params, static, keys)
    pick = lambda new, old: jnp.where(mask.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)
    new_state = jax.tree.map(pick, fresh, state)
    # An environment that is not reset keeps its key too (jnp.where above): its random sequence is its own.
    metrics = jax.vmap(zero_metrics, in_axes=(None, None, 0))(params, static, new_state)
    return new_state, flat_observation(new_state.history), metrics


@functools.partial(jax.jit, static_argnums=(2,))
def _batched_reset_yaw(template, params, static, keys, yaw):
    state = jax.vmap(reset_one, in_axes=(None, None, None, 0, 0))(template, params, static, keys, yaw)
    metrics = jax.vmap(zero_metrics, in_axes=(None, None, 0))(params, static, state)
    return state, flat_observation(state.history), metrics


def _cast_tree(tree, float_dtype, like=None):
    """Float leaves to `float_dtype`; with `like` (a tree of ShapeDtypeStructs), every leaf to its dtype."""
    if like is not None:
        return jax.tree.map(lambda x, s: jnp.asarray(x, s.dtype), tree, like)
    def cast(x):
        if isinstance(x, (jax.Array, np.ndarray)) and jnp.issubdtype(x.dtype, jnp.floating):
            return jnp.asarray(x, float_dtype)
        return x
    return jax.tree.map(cast, tree)


class BatchedTrot:
    """N Laelaps trotting on level ground, stepped together by one compiled MJX program.

    Args:
      task_name: one of `SUPPORTED_TASKS`, or N of them (a batch may mix the reward variants: the tasks must agree on
        every other setting).
      num_envs: N.
      seed: PRNG seed; environment i draws from `fold_in(PRNGKey(seed), i)`, so its episodes do not depend on N.
      task_kwargs: suite task arguments (TaskConfig fields; `drivetrain`, `ankle_preload`, `total_mass` shape the
        model as in `suite.load`).
      float64: run the physics in float64 (turns on `jax_enable_x64`, process-wide). None (default): float64 on
        a CPU backend (more accurate, and faster there: the solver converges) or when x64 is already on; float32
        on a GPU.
      device: a jax device (default: JAX's default device).

    Methods take and return jax arrays with a leading batch axis: `reset(mask)` -> (observation (N, 90), metrics),
    `step(action (N, 12) [m])` -> dict (see `step_one`).
    """

    def __init__(self, task_name: str = "trot_energy", num_envs: int = 1, seed: int = 0,
                 task_kwargs: Optional[Dict[str, Any]] = None, float64: Optional[bool] = None, device=None):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs={num_envs} must be >= 1")
        if float64 is None:
            float64 = bool(jax.config.jax_enable_x64) or jax.default_backend() == "cpu"
        if jax.default_backend() == "cpu" and _LAPACK_DEADLOCK(jax.__version__):
            warnings.warn(f"jax {jax.__version__} on the CPU: its batched LAPACK Cholesky (the Newton solver's) can "
                          "deadlock (seen here at num_envs=64); use jax < 0.10 or >= 0.11.1 (pip install "
                          "'laelaps_dmc[mjx]' picks one)", RuntimeWarning, stacklevel=2)
        if float64 and not jax.config.jax_enable_x64:
            jax.config.update("jax_enable_x64", True)
        self.float_dtype = jnp.float64 if float64 else jnp.float32
        self.num_envs = int(num_envs)
        names = (task_name,) * self.num_envs if isinstance(task_name, str) else tuple(task_name)
        if len(names) != self.num_envs:
            raise ValueError(f"{len(names)} task names for num_envs={self.num_envs}")
        self.task_names, self.task_name = names, names[0]
        task_kwargs = dict(task_kwargs or {})
        robot_kwargs = {k: task_kwargs[k] for k in ("drivetrain", "ankle_preload", "total_mass") if k in task_kwargs}
        self.mj_model = build_model(**robot_kwargs)
        self.device = device if device is not None else jax.devices()[0]
        with jax.default_device(self.device):
            params, self.static, self.config = task_params(names[0], task_kwargs, self.mj_model, self.float_dtype)
            indices = []
            for name in names:
                config = task_params(name, task_kwargs, self.mj_model, self.float_dtype)[2]
                if dataclasses.replace(config, reward=self.config.reward) != self.config:
                    raise ValueError(f"tasks {names[0]!r} and {name!r} differ beyond the reward")
                indices.append(JAX_REWARD_NAMES.index(config.reward))
            self.params = params._replace(reward_index=jnp.asarray(indices, jnp.int32))
            mj_data = mujoco.MjData(self.mj_model)
            mujoco.mj_resetDataKeyframe(self.mj_model, mj_data, self.mj_model.key(scene.HOME_KEY).id)
            mujoco.mj_forward(self.mj_model, mj_data)
            model = _cast_tree(_mjx.put_model(self.mj_model), self.float_dtype)
            data = _cast_tree(_mjx.put_data(self.mj_model, mj_data), self.float_dtype)
            # mjx.step's output dtypes (int64 indices under x64): the scan's carry must keep them.
            self.template = _cast_tree(data, None, like=jax.eval_shape(_mjx.step, model, data))
            self.model = model
            self.keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(int(seed)), i))(
                jnp.arange(self.num_envs))
            self.state, self.observation, self.metrics = _batched_reset(
                self.template, self.params, self.static, self._seed_state(self.keys), jnp.ones(self.num_envs, bool))

    def _seed_state(self, keys):
        one = reset_one(self.template, self.params, self.static, keys[0])
        state = jax.tree.map(lambda x: jnp.broadcast_to(x, (self.num_envs,) + x.shape), one)
        return state._replace(key=keys)

    @property
    def metric_keys(self) -> Tuple[str, ...]:
        """`Trot.metric_keys` of the first environment's task (schema keys, then its reward's channels)."""
        return metrics_lib.task_metric_keys(rewards.channels(self.config.reward, self.config.weights))

    @property
    def observation_dim(self) -> int:
        return self.static.history * IMU_CHANNELS

    def seed(self, seed: int) -> None:
        """New per-environment keys and a reset of every environment."""
        self.keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(int(seed)), i))(
            jnp.arange(self.num_envs))
        self.state = self.state._replace(key=self.keys)
        self.reset()

    def reset(self, mask=None):
        """Resets the environments where `mask` (N,) bool is True (all when None). Returns (observation, metrics)."""
        mask = jnp.ones(self.num_envs, bool) if mask is None else jnp.asarray(mask, bool).reshape(self.num_envs)
        self.state, obs, metrics = _batched_reset(self.template, self.params, self.static, self.state, mask)
        return obs, metrics

    def reset_to(self, yaw):
        """Resets every environment to the home stance with the given initial yaws (N,) [rad] (tests)."""
        yaw = jnp.asarray(yaw, self.float_dtype).reshape(self.num_envs)
        keys = self.state.key
        self.state, obs, metrics = _batched_reset_yaw(self.template, self.params, self.static, keys, yaw)
        return obs, metrics

    def step(self, action):
        """One agent step of every environment with physical actions (N, 12) [m] (clipped to eq. 10)."""
        action = jnp.asarray(action, self.float_dtype).reshape(self.num_envs, -1)
        self.state, out = _batched_step(self.model, self.params, self.static, self.state, action)
        return out
