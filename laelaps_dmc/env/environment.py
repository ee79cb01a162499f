"""A composer Environment that steps MuJoCo in C between the 500 Hz control ticks.

Stock `composer.Environment.step` runs Python hooks and the observation updater around every physics substep
(2500 per agent step here), which costs 1.3-1.9x raw `mj_step` (docs/sources.md, "dm_control / MuJoCo / TorchRL
behaviour we rely on"). The Trot task
only acts at its control ticks and its observables only sample on ticks, so `LaelapsEnvironment.step` runs, per tick,
`task.control_tick` and then `substeps_per_tick` physics steps in one C call, and advances the observation updater
by the same count. The sequence mj_step2, mj_step x (k-1), mj_step1 is exactly what k calls of dm_control's
legacy `Physics.step()` do, so the trajectory is the same as the per-substep path (`fast_path=False`); a test checks it.
"""

from __future__ import annotations

import dm_env
import mujoco
from dm_control import composer

_SUBSTEP_HOOKS = ("before_substep", "after_substep")


class LaelapsEnvironment(composer.Environment):
    """`composer.Environment` for `laelaps_dmc.env.tasks.Trot` with the multi-rate fast path.

    Args:
      task: a Trot task (anything with `control_tick`, `substeps_per_tick`, `ticks_per_control_step`).
      fast_path: True steps MuJoCo in C between control ticks; False uses composer's per-substep loop, where the
        task's `before_substep` runs the ticks (the reference the fast path is tested against).
      **kwargs: passed to `composer.Environment`.
    """

    def __init__(self, task, *, fast_path: bool = True, **kwargs):
        # Arenas whose per-episode regeneration changes the MJCF need a recompile every episode; others do not.
        arena = getattr(task, "arena", None)
        kwargs.setdefault("recompile_mjcf_every_episode", bool(getattr(arena, "recompile_on_regenerate", False)))
        kwargs.setdefault("strip_singleton_obs_buffer_dim", True)
        self._fast_path = bool(fast_path)
        self._tick_callbacks = []
        super().__init__(task, **kwargs)
        if self._fast_path:
            self._check_no_substep_hooks()

    @property
    def fast_path(self) -> bool:
        return self._fast_path

    def _check_no_substep_hooks(self):
        for entity in self._task.root_entity.iter_entities():
            for hook in _SUBSTEP_HOOKS:
                if getattr(type(entity), hook) is not getattr(composer.Entity, hook):
                    raise ValueError(f"{type(entity).__name__}.{hook} is a per-substep hook, which the fast path "
                                     "skips; build the environment with fast_path=False")
        if type(self._task).after_substep is not composer.Task.after_substep:
            raise ValueError("the task's after_substep hook would be skipped by the fast path; use fast_path=False")

    def add_extra_hook(self, hook_name, hook_callable):
        if self._fast_path and hook_name in _SUBSTEP_HOOKS:
            raise ValueError(f"extra {hook_name!r} hooks are skipped by the fast path; use fast_path=False")
        super().add_extra_hook(hook_name, hook_callable)

    def add_tick_callback(self, callback):
        """Calls `callback(physics)` after every control tick (every `task.pv_timestep` of simulated time).

        For observers only (rendering, logging): a callback must not change the physics state. Works on both the
        fast and the per-substep path.
        """
        if not callable(callback):
            raise ValueError(f"tick callback {callback!r} is not callable")
        self._tick_callbacks.append(callback)

    def remove_tick_callback(self, callback):
        self._tick_callbacks.remove(callback)

    def _substep(self, action):
        super()._substep(action)
        # Per-substep path: the tick ends after every `substeps_per_tick` substeps.
        if self._tick_callbacks and self._task._substep % self._task.substeps_per_tick == 0:  # pylint: disable=protected-access
            for callback in self._tick_callbacks:
                callback(self._physics_proxy)

    def _next_observation_due(self) -> float:
        """Updater step count at which the next enabled observable samples (inf when none is scheduled)."""
        schedules = [e.update_schedule[0][0] for e in self._observation_updater._enabled_list  # pylint: disable=protected-access
                     if e.update_schedule]
        return min(schedules) if schedules else float("inf")

    def _advance_observations(self, n_substeps: int, next_due: float) -> float:
        """Same as `n_substeps` calls of `Updater.update()`, given that no observable falls due strictly inside the
        span (checked at the end of the step). Returns the new next-due step count."""
        updater = self._observation_updater
        target = updater._step_counter + n_substeps  # pylint: disable=protected-access
        if n_substeps == 0 or target < next_due:
            updater._step_counter = target  # pylint: disable=protected-access
            return next_due
        updater._step_counter = target - 1  # pylint: disable=protected-access
        updater.update()
        return self._next_observation_due()

    def _check_observation_schedule(self):
        updater = self._observation_updater
        for enabled in updater._enabled_list:  # pylint: disable=protected-access
            if enabled.update_schedule and enabled.update_schedule[0][0] <= updater._step_counter:  # pylint: disable=protected-access
                raise RuntimeError("an observable fell due between control ticks, which the fast path cannot "
                                   "sample; give it an update_interval that is a multiple of the tick, or use "
                                   "fast_path=False")

    def step(self, action):
        if not self._fast_path:
            return super().step(action)
        if self._reset_next_step:
            self._reset_next_step = False
            return self.reset()

        task = self._task
        physics = self._physics
        self._hooks.before_step(self._physics_proxy, action, self._random_state)
        self._observation_updater.prepare_for_next_control_step()
        model, data = physics.model.ptr, physics.data.ptr
        k = task.substeps_per_tick
        n_ticks = task.ticks_per_control_step
        next_due = self._next_observation_due()
        with physics.check_invalid_state():  # raises PhysicsError on divergence, like Physics.step()
            for i in range(n_ticks):
                task.control_tick(self._physics_proxy)
                mujoco.mj_step2(model, data)
                if k > 1:
                    mujoco.mj_step(model, data, k - 1)
                mujoco.mj_step1(model, data)
                # The final substep's update waits until after the after_step hooks, as in composer.
                next_due = self._advance_observations(k if i < n_ticks - 1 else k - 1, next_due)
                for callback in self._tick_callbacks:
                    callback(self._physics_proxy)
        self._hooks.after_step(self._physics_proxy, self._random_state)
        self._observation_updater.update()
        self._check_observation_schedule()

        reward = task.get_reward(self._physics_proxy)
        discount = task.get_discount(self._physics_proxy)
        terminating = task.should_terminate_episode(self._physics_proxy) or physics.time() >= self._time_limit
        obs = self._observation_updater.get_observation()
        if not terminating:
            return dm_env.TimeStep(dm_env.StepType.MID, reward, discount, obs)
        self._reset_next_step = True
        return dm_env.TimeStep(dm_env.StepType.LAST, reward, discount, obs)
