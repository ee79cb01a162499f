r"""Watches a policy drive a Laelaps task in dm_control's interactive viewer: `python -m laelaps_dmc.view`.

    python -m laelaps_dmc.view --task trot_energy --policy agents/trot_energy/policy.pt
    python -m laelaps_dmc.view --task trot --policy nominal
    python -m laelaps_dmc.view --policy constant:agents/tuned_gait/gait.json --paused

Needs a display (X11 or Wayland; on a headless machine `xvfb-run -a python -m laelaps_dmc.view ...`) and GLFW: the
viewer renders through a GLFW window, so the tool restarts itself once with MUJOCO_GL=glfw when the package chose
another backend (it defaults to EGL for offscreen rendering). For videos without a display: `laelaps_dmc.rollout`.

Keys are dm_control's (F1 lists them): space pauses, right arrow advances one frame while paused, backspace restarts
the episode, ] and [ cycle the cameras (laelaps/tracking follows the robot), - and = slow down / speed up time;
double-click a body, then Ctrl + right-drag pushes it (the push acts on the next 0.5 s agent step).

The agent acts at 2 Hz, so dm_control's viewer alone would redraw once per 0.5 s agent step. `PolicyPlayback` runs
each agent step in full on the real environment, records the state every few 500 Hz control ticks
(`--frame_rate`, default 50 frames per simulated second) and plays them back on a copy of the physics that the
window shows. The simulation itself is untouched by the viewer: its trajectory is the one a headless loop with the
same seed and policy gives (tested).
"""

from __future__ import annotations

import os
import sys
from typing import Callable, Optional

import dm_env
import mujoco
import numpy as np
from absl import flags

from laelaps_dmc import cli

#: Playback frames per simulated second (the window redraws at up to the display's rate; 50 Hz looks smooth).
FRAME_RATE = 50.0
#: What a playback frame restores on the shown physics. Not xfrc_applied: the viewer writes the mouse push there.
_FRAME_STATE = (mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL
                | mujoco.mjtState.mjSTATE_ACT | mujoco.mjtState.mjSTATE_MOCAP_POS
                | mujoco.mjtState.mjSTATE_MOCAP_QUAT | mujoco.mjtState.mjSTATE_EQ_ACTIVE)
#: Set in the environment of the process restarted with MUJOCO_GL=glfw, so it does not restart again.
_RESTARTED = "LAELAPS_DMC_VIEW_RESTARTED"


class PolicyPlayback(dm_env.Environment):
    """A dm_env for `dm_control.viewer`: each agent step is played back as frames at `frame_rate` [1/s].

    `step(action)` ignores the viewer's action: at the start of an agent step it calls `policy(observation)` and
    steps the real environment by 0.5 s, recording the state every `stride` control ticks; this and the next
    steps show those frames one by one on `physics` (a copy sharing the model) and return MID, the last frame
    returns the real TimeStep. `physics.data.time` therefore advances 1 / frame_rate per call, which is how the
    viewer paces real time.

    Args:
      env: a Laelaps environment (`suite.load`), with `add_tick_callback` and `task.pv_timestep`.
      policy: observation dict -> action (12,) [m] (`policy.make_policy`).
      frame_rate: frames per simulated second; 1 / control_timestep (2) shows only the agent steps.
      seconds: simulated seconds after which `on_done` is called once, or at the episode's end if that comes first
        (None: never).
      on_done: callable with no arguments, e.g. closing the viewer window.
    """

    def __init__(self, env, policy: Callable, frame_rate: float = FRAME_RATE, seconds: Optional[float] = None,
                 on_done: Optional[Callable[[], None]] = None):
        if not frame_rate > 0:
            raise ValueError(f"frame_rate={frame_rate!r}: expected a positive number of frames per second")
        self._env, self._policy = env, policy
        self._seconds, self._on_done = seconds, on_done
        task = env.task
        ticks_per_step = int(task.ticks_per_control_step)
        self.stride = int(min(ticks_per_step, max(1, round(1.0 / (frame_rate * task.pv_timestep)))))
        self._physics = env.physics.copy(share_model=True)  # what the window shows
        self._frames = []
        self._ticks = 0
        self._last = None
        self._done_called = False
        self.agent_steps = 0
        env.add_tick_callback(self._on_tick)

    # ------------------------------------------------------------------------------------------ dm_env interface
    @property
    def physics(self):
        """The physics the viewer renders (a copy; the real one is `environment.physics`)."""
        return self._physics

    @property
    def environment(self):
        return self._env

    @property
    def frames_left(self) -> int:
        """Frames of the current agent step not shown yet (0 at an agent-step boundary)."""
        return len(self._frames)

    def action_spec(self):
        return self._env.action_spec()

    def observation_spec(self):
        return self._env.observation_spec()

    def reset(self) -> dm_env.TimeStep:
        self._frames.clear()
        self._last = self._env.reset()
        self.agent_steps = 0
        self._done_called = False
        self._show(self._state(self._env.physics))
        return self._last

    def step(self, action=None) -> dm_env.TimeStep:
        """Shows the next frame; starts the next agent step (policy + 0.5 s of physics) when none is left."""
        del action  # the policy acts, not the viewer's default action
        if self._last is None or self._last.last():
            return self.reset()
        if self._done_called:  # --seconds reached: end the viewer's episode instead of starting another step
            return self._last._replace(step_type=dm_env.StepType.LAST)
        if not self._frames:
            self._agent_step()
        self._show(self._frames.pop(0))
        if self._frames:
            return dm_env.TimeStep(dm_env.StepType.MID, 0.0, 1.0, self._last.observation)
        self._maybe_done()
        return self._last

    def close(self):
        self._env.remove_tick_callback(self._on_tick)
        self._physics.free()

    # -------------------------------------------------------------------------------------------------- helpers
    def _agent_step(self):
        real = self._env.physics
        action = self._policy(self._last.observation)
        # A push from the viewer's mouse is written into the shown physics; it acts on this whole agent step.
        real.data.xfrc_applied[:] = self._physics.data.xfrc_applied
        self._ticks = 0
        self._last = self._env.step(action)
        real.data.xfrc_applied[:] = 0.0
        self.agent_steps += 1
        final = self._state(real)
        if not self._frames or not np.array_equal(self._frames[-1], final):
            self._frames.append(final)  # the step's end state is always the last frame

    def _on_tick(self, physics):
        self._ticks += 1
        if self._ticks % self.stride == 0:
            self._frames.append(self._state(physics))

    @staticmethod
    def _state(physics) -> np.ndarray:
        state = np.empty(mujoco.mj_stateSize(physics.model.ptr, _FRAME_STATE))
        mujoco.mj_getState(physics.model.ptr, physics.data.ptr, state, _FRAME_STATE)
        return state

    def _show(self, state: np.ndarray):
        model, data = self._physics.model.ptr, self._physics.data.ptr
        mujoco.mj_setState(model, data, state, _FRAME_STATE)
        mujoco.mj_forward(model, data)  # positions of bodies, sites, tendons for the renderer

    def _maybe_done(self):
        """Calls on_done once, at `seconds` of simulated time or at an earlier end of the episode."""
        if self._seconds is None or self._done_called or self._on_done is None:
            return
        if self._last.last() or self._env.physics.data.time >= self._seconds - 1e-9:
            self._done_called = True
            self._on_done()


def has_display() -> bool:
    """Whether a window can be opened: an X11 or Wayland display is named in the environment."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def launch(playback_factory: Callable[[Optional[Callable[[], None]]], PolicyPlayback], *, paused: bool = False,
           title: str = "Laelaps II", width: int = 1024, height: int = 768) -> PolicyPlayback:
    """Opens dm_control's viewer on the environment `playback_factory(close_window)` returns; blocks until the
    window is closed (by the user, or by the playback calling `close_window`). Returns the playback."""
    import glfw
    from dm_control.viewer import application

    app = application.Application(title=title, width=width, height=height)
    # dm_control.viewer has no public API to close its window or to start running: its event loop ends when GLFW
    # says the window should close, and it starts paused (dm-control is pinned, so these attributes are stable).
    window = app._window._context.window  # pylint: disable=protected-access
    playback = playback_factory(lambda: glfw.set_window_should_close(window, True))
    app._pause_subject.value = bool(paused)  # pylint: disable=protected-access
    app.launch(environment_loader=playback)  # the same playback on restart (backspace): reset() starts over
    return playback


def summary(playback: PolicyPlayback) -> str:
    """One line: simulated time [s], agent steps, and the task's episode metrics so far."""
    from laelaps_dmc.env.metrics import COT_UNDEFINED
    env = playback.environment
    metrics = env.task.metrics
    parts = [f"{env.physics.data.time:.1f} s simulated", f"{playback.agent_steps} agent steps"]
    for key, label, unit in (("distance", "distance", " m"), ("energy_total", "energy", " J"),
                             ("cost_of_transport", "CoT", "")):
        if key == "cost_of_transport" and metrics.get(key) == COT_UNDEFINED:
            parts.append("CoT undefined (no forward progress)")
        elif key in metrics:
            parts.append(f"{label} {metrics[key]:.4g}{unit}")
    return ", ".join(parts)


# ================================================================================================== command line

def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module)."""
    flags.DEFINE_string("task", "trot_energy", "task name (laelaps_dmc.suite)", flag_values=fv)
    flags.DEFINE_string("policy", "nominal", "nominal (the task's constant trotting action), random (seeded), "
                        "constant:PATH.json, or a policy.pt path", flag_values=fv)
    flags.DEFINE_integer("seed", 0, "seed of the environment and the random policy", flag_values=fv)
    flags.DEFINE_string("task_kwargs", "{}", "JSON dict of suite.load task_kwargs", flag_values=fv)
    flags.DEFINE_bool("paused", False, "open the window paused (space starts)", flag_values=fv)
    flags.DEFINE_float("seconds", 0.0, "close the window after this many simulated seconds, or at the episode's "
                       "end if earlier (0: stay open)", flag_values=fv)
    flags.DEFINE_float("frame_rate", FRAME_RATE, "playback frames per simulated second (2: agent steps only)",
                       flag_values=fv)
    flags.DEFINE_integer("width", 1024, "window width [px]", flag_values=fv)
    flags.DEFINE_integer("height", 768, "window height [px]", flag_values=fv)


def check_flags(fv) -> dict:
    """The flags as suite.load / PolicyPlayback arguments; FlagError naming a bad value."""
    from laelaps_dmc import suite
    tasks = suite.TASKS_BY_DOMAIN[suite.DOMAIN]
    cli.check(fv.task in tasks, "task", fv.task, f"one of {', '.join(tasks)}")
    cli.check(fv.seconds >= 0, "seconds", fv.seconds, "a number of seconds >= 0 (0: stay open)")
    cli.check(fv.frame_rate > 0, "frame_rate", fv.frame_rate, "a positive number of frames per second")
    cli.check(fv.width >= 1, "width", fv.width, "an integer >= 1")
    cli.check(fv.height >= 1, "height", fv.height, "an integer >= 1")
    task_kwargs = cli.json_dict("task_kwargs", fv.task_kwargs)
    task_kwargs.setdefault("random", fv.seed)
    return {"task": fv.task, "task_kwargs": task_kwargs}


def make_env_and_policy(task: str, policy_spec: str, seed: int, task_kwargs: dict):
    """The environment (`suite.load`) and the policy (`policy.make_policy`: nominal, random, constant:PATH.json or a
    policy.pt path). Raises ValueError / FileNotFoundError naming the bad task, kwargs or policy."""
    from laelaps_dmc import suite
    from laelaps_dmc.learning.policy import make_policy
    env = suite.load(suite.DOMAIN, task, task_kwargs=task_kwargs)
    return env, make_policy(policy_spec, env, seed=seed)


def _restart_with_glfw() -> None:
    """Replaces this process by the same command with MUJOCO_GL=glfw (dm_control picks its backend at import)."""
    from dm_control import _render
    if _render.BACKEND == "glfw":
        return
    if os.environ.get(_RESTARTED):
        raise cli.FlagError(f"MUJOCO_GL=glfw did not select GLFW (dm_control backend {_render.BACKEND!r}); the viewer "
                            "needs GLFW and an OpenGL display")
    env = dict(os.environ, MUJOCO_GL="glfw", **{_RESTARTED: "1"})
    # dm_control's EGL / OSMesa backend exported PYOPENGL_PLATFORM for itself; with it PyOpenGL would not find the
    # window's GLX context. Unset, PyOpenGL picks the platform of the session (GLX on X11).
    if env.get("PYOPENGL_PLATFORM") in ("egl", "osmesa"):
        del env["PYOPENGL_PLATFORM"]
    sys.stdout.flush()
    os.execve(sys.executable, [sys.executable, "-m", "laelaps_dmc.view", *sys.argv[1:]], env)


def main(argv):
    cli.no_positional_args(argv)
    fv = flags.FLAGS
    args = check_flags(fv)
    if not has_display():
        raise cli.FlagError("no display: DISPLAY / WAYLAND_DISPLAY are not set. The viewer opens a window; on a "
                            "headless machine run it under xvfb-run -a, or write a video with python -m "
                            "laelaps_dmc.rollout")
    _restart_with_glfw()

    env, policy = make_env_and_policy(args["task"], fv.policy, fv.seed, args["task_kwargs"])
    seconds = fv.seconds or None
    playback = launch(lambda close: PolicyPlayback(env, policy, fv.frame_rate, seconds=seconds, on_done=close),
                      paused=fv.paused, title=f"Laelaps II: {args['task']}, policy {fv.policy}", width=fv.width,
                      height=fv.height)
    print(f"viewed {args['task']} with policy {fv.policy}: {summary(playback)}")
    playback.close()
    return 0


if __name__ == "__main__":
    define_flags()
    cli.run(main)
