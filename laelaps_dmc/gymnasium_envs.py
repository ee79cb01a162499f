"""Gymnasium ids for the Laelaps tasks, through shimmy's dm_control adapter, for SB3 / CleanRL users.

    import gymnasium
    import laelaps_dmc  # registers the ids below (when gymnasium and shimmy are installed)

    env = gymnasium.make("laelaps_dmc/TrotEnergy-v0")
    observation, info = env.reset(seed=0)          # float32 (90,): the eq. (11) vector, as load_policy reads it
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())

One id per task of `suite.TASKS_BY_DOMAIN["laelaps"]` (`ENV_IDS`): laelaps_dmc/Trot-v0, TrotEnergy-v0,
TrotMechEnergy-v0, TrotJointAccel-v0, TreadmillTrotEnergy-v0, TrotEnergyGains-v0 (16-number action),
SlopeTrotEnergy-v0, RoughTrotEnergy-v0, TerrainTrotEnergy-v0. Keyword arguments of `gymnasium.make` go to
`make_env`: `task_kwargs`, `environment_kwargs` (as `suite.load`), `render_mode` ("rgb_array", "depth_array",
"multi_camera"; offscreen, one frame per agent step) and `render_kwargs` (`physics.render` arguments; default: the
side tracking camera, 320x240).

  * observation_space: Box(-inf, inf, (90,), float32): `observations.flatten_observation` of the dm_env
    observation (IMU velocity [m/s], gyro [rad/s], roll-pitch-yaw [rad], 10-frame histories, oldest first), plus
    step_progress (91) and the last action (+ its size) when the task enables them. The same vector the TorchRL
    agent and `load_policy` use.
  * action_space: Box(low, high, (12,), float64), `env.action_spec()`: (x0, y0, a) per leg RF, RH, LF, LH [m].
    Physical units, not [-1, 1]: SB3's SAC rescales Box actions itself; CleanRL's SAC scales by the bounds.
  * One step is one agent step, 0.5 s of simulated time. `terminated` on a fall (dm_env discount 0), `truncated`
    at the time limit (30 s, 60 steps) or the 4 m goal (discount 1), so bootstrapping is right at the goal.
  * Seeding: `reset(seed=s)` reseeds composer's RandomState (shimmy), which every task hook draws from.
  * The task's metrics (energies [J], distance [m], cost of transport) are in `env.unwrapped.task.metrics`.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional

import numpy as np

from laelaps_dmc.env import observations as obs_lib
from laelaps_dmc import suite

NAMESPACE = "laelaps_dmc"
VERSION = 0
#: gymnasium id of each task: "trot_energy" -> "laelaps_dmc/TrotEnergy-v0".
ENV_IDS = {task: f"{NAMESPACE}/{''.join(w.capitalize() for w in task.split('_'))}-v{VERSION}"
           for task in suite.TASKS_BY_DOMAIN[suite.DOMAIN]}
_DEFAULT_RENDER_KWARGS = {"width": 320, "height": 240}
#: Offscreen modes only: shimmy's "human" mode redraws once per 0.5 s agent step; `python -m laelaps_dmc.view` is
#: the interactive viewer. "multi_camera" tiles every camera of the model.
RENDER_MODES = ("rgb_array", "depth_array", "multi_camera")


def available() -> bool:
    """Whether gymnasium and shimmy (the `gymnasium` extra) can be imported."""
    try:
        import gymnasium  # noqa: F401
        import shimmy  # noqa: F401
    except ImportError:
        return False
    return True


def _require():
    if not available():
        raise ImportError("the gymnasium environments need gymnasium and shimmy: "
                          "pip install 'laelaps_dmc[gymnasium]' (or pip install gymnasium 'shimmy[dm-control]')")


def flat_observation_space(observation_spec: Mapping[str, Any]):
    """Box(-inf, inf, (n,), float32) for the flat eq. (11) vector of a dm_env observation spec."""
    from gymnasium import spaces
    n = sum(int(np.prod(observation_spec[k].shape)) for k in obs_lib.observation_keys(observation_spec))
    return spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)


def make_env(task_name: str = "trot_energy", task_kwargs: Optional[Mapping[str, Any]] = None,
             environment_kwargs: Optional[Mapping[str, Any]] = None, render_mode: Optional[str] = None,
             render_kwargs: Optional[Mapping[str, Any]] = None):
    """The gymnasium environment of `task_name` (the entry point of every id in `ENV_IDS`).

    Raises ValueError for an unknown task or bad task_kwargs (from `suite.load`), ImportError without the extra.
    """
    _require()
    from gymnasium.wrappers import TransformObservation
    from shimmy.dm_control_compatibility import DmControlCompatibilityV0

    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode={render_mode!r} is not supported; expected None or one of {list(RENDER_MODES)} "
                         "(for a window: python -m laelaps_dmc.view)")
    if render_kwargs is None:
        render_kwargs = dict(_DEFAULT_RENDER_KWARGS)
        if render_mode in ("rgb_array", "depth_array"):  # multi_camera renders every camera itself
            from laelaps_dmc.rollout import DEFAULT_CAMERA
            render_kwargs["camera_id"] = DEFAULT_CAMERA
    dm_env = suite.load(suite.DOMAIN, task_name, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs)
    env = DmControlCompatibilityV0(dm_env, render_mode=render_mode, render_kwargs=dict(render_kwargs or {}))
    # shimmy writes control_timestep * 1000 (500 here) into the class-wide metadata; frames come once per agent
    # step, so video writers (gymnasium's RecordVideo) need 1 / control_timestep = 2 fps.
    env.metadata = dict(env.metadata, render_modes=list(RENDER_MODES), render_fps=1.0 / dm_env.control_timestep())
    env.close = _once(env.close)
    return TransformObservation(env, obs_lib.flatten_observation, flat_observation_space(dm_env.observation_spec()))


def _once(close):
    """`close` that runs once: shimmy's frees the physics and raises when called again, and gymnasium expects a
    second close() to be a no-op (check_env warns otherwise)."""
    done = []

    def close_once():
        if not done:
            done.append(True)
            close()
    return close_once


def register_envs() -> tuple:
    """Registers `ENV_IDS` with gymnasium (idempotent); returns the ids, or () when gymnasium is not installed."""
    try:
        import gymnasium
    except ImportError:  # an optional extra: `import laelaps_dmc` works without it
        return ()
    for task, env_id in ENV_IDS.items():
        if env_id not in gymnasium.registry:  # importing twice must not re-register (gymnasium warns)
            gymnasium.register(id=env_id, entry_point=f"{__name__}:make_env", kwargs={"task_name": task})
    return tuple(ENV_IDS.values())


register_envs()
