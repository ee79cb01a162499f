"""Trained policies as plain files: `policy.pt` holds the actor's MLP weights plus what is needed to rebuild it.

    from laelaps_dmc import load_policy
    from laelaps_dmc.env import suite
    policy = load_policy("runs/trot_energy_sac/policy.pt")
    env = suite.load("laelaps", policy.task_name)
    timestep = env.reset()
    action = policy(timestep.observation)   # float64 (12,), inside env.action_spec() bounds

The file is a dict of tensors and plain data only (loaded with `torch.load(..., weights_only=True)`, so a shared
policy file cannot run code on the machine that loads it):

    format        "laelaps_dmc.policy"          version  1
    task_name     str                            step     training step the weights are from
    obs_dim       int (90)                       observation_keys  [str] (eq. 11 order; flatten_observation)
    action_dim    int (12)                       action_low / action_high  [float] * 12
    hidden_sizes  [int]                          activation  "relu" | "tanh" | "elu"
    layers        [{"weight": Tensor, "bias": Tensor}, ...]   the Linear layers of the actor MLP, input first
    config        dict of plain data (the training settings)
    versions      {"mujoco": str, "dm-control": str}: the physics libraries of the process that wrote the file

The MLP outputs 2 * action_dim numbers (loc, pre-softplus scale, TorchRL's NormalParamExtractor); the policy is
the deterministic mode of TorchRL's TanhNormal: u = tanh(loc), action = mid + half_range * u, clipped to the
bounds. A file trained with an action prior also holds `action_prior` [float] * action_dim, and then
action = prior + u (high - prior) for u >= 0, prior + u (prior - low) for u < 0 (`laelaps_dmc.learning.action_prior`).
No TorchRL code is needed here.

`load_policy` warns (`versions.VersionMismatchWarning`, one line) when the file was made with another mujoco or
dm-control than the installed one: from its "versions" entry, else its config's, else the config.json next to it
(files written before the entry); without any of them it says nothing.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Callable, Dict, Mapping, Optional

import numpy as np
import torch
from torch import nn

from laelaps_dmc.learning import action_prior
from laelaps_dmc.learning.action_prior import load_constant_action  # noqa: F401  (constant:PATH.json; public here too)
from laelaps_dmc import versions as versions_lib
from laelaps_dmc.env.observations import flatten_observation

POLICY_FORMAT = "laelaps_dmc.policy"
POLICY_VERSION = 1
#: Hidden activations by name: the one table, used by the training factories and by `build_mlp`.
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}
_REQUIRED = ("format", "version", "task_name", "obs_dim", "action_dim", "action_low", "action_high", "layers",
             "activation")


def build_mlp(layers, activation: str) -> nn.Sequential:
    """nn.Sequential(Linear, act, ..., Linear) from a list of {"weight", "bias"} dicts."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"unknown activation {activation!r}; expected one of {sorted(ACTIVATIONS)}")
    modules = []
    for i, layer in enumerate(layers):
        weight, bias = layer["weight"], layer["bias"]
        linear = nn.Linear(weight.shape[1], weight.shape[0])
        with torch.no_grad():
            linear.weight.copy_(weight)
            linear.bias.copy_(bias)
        modules.append(linear)
        if i < len(layers) - 1:
            modules.append(ACTIVATIONS[activation]())
    return nn.Sequential(*modules)


def mlp_layers(mlp: nn.Module):
    """The Linear layers of an MLP as a list of {"weight", "bias"} CPU tensors (the policy-file format)."""
    return [{"weight": m.weight.detach().cpu().clone(), "bias": m.bias.detach().cpu().clone()}
            for m in mlp.modules() if isinstance(m, nn.Linear)]


class Policy:
    """Deterministic policy: observation (dm_env dict or flat (obs_dim,) array) -> float64 action (action_dim,)."""

    def __init__(self, data: Mapping[str, Any], device="cpu", path: str = "<memory>"):
        self.path = path
        self.task_name = str(data["task_name"])
        self.obs_dim = int(data["obs_dim"])
        self.action_dim = int(data["action_dim"])
        self.observation_keys = tuple(data.get("observation_keys", ()))
        self.action_low = np.asarray(data["action_low"], dtype=np.float64)
        self.action_high = np.asarray(data["action_high"], dtype=np.float64)
        self.step = int(data.get("step", -1))
        self.config = dict(data.get("config", {}))
        self.device = torch.device(device)
        if self.action_low.shape != (self.action_dim,) or self.action_high.shape != (self.action_dim,):
            raise ValueError(f"policy file {path}: action bounds do not have shape ({self.action_dim},)")
        self.net = build_mlp(data["layers"], str(data["activation"])).to(self.device).eval()
        first, last = data["layers"][0]["weight"], data["layers"][-1]["weight"]
        if first.shape[1] != self.obs_dim or last.shape[0] != 2 * self.action_dim:
            raise ValueError(f"policy file {path}: layer shapes {tuple(first.shape)} ... {tuple(last.shape)} do not "
                             f"match obs_dim={self.obs_dim}, action_dim={self.action_dim}")
        prior = data.get("action_prior")
        self.action_prior = None if prior is None else action_prior.check(prior, self.action_low, self.action_high)
        try:
            self.action_prior_map = action_prior.check_map(str(data.get("action_prior_map", action_prior.PIECEWISE)))
        except ValueError as e:
            raise ValueError(f"policy file {path}: {e}") from None
        #: The mujoco / dm-control versions the file records (`recorded_versions`), None when unknown.
        self.versions = recorded_versions(data, path)

    def flat_observation(self, observation) -> np.ndarray:
        if isinstance(observation, Mapping):
            flat = flatten_observation(observation)
        else:
            flat = np.asarray(observation, dtype=np.float32).reshape(-1)
        if flat.shape != (self.obs_dim,):
            raise ValueError(f"observation has {flat.shape[0]} entries; this policy ({self.path}) expects "
                             f"{self.obs_dim}")
        return flat

    @torch.no_grad()
    def loc(self, observation) -> np.ndarray:
        """The pre-tanh mean (loc) of the TanhNormal for one observation."""
        x = torch.as_tensor(self.flat_observation(observation), dtype=torch.float32, device=self.device)
        return self.net(x)[: self.action_dim].double().cpu().numpy()

    def __call__(self, observation) -> np.ndarray:
        action = action_prior.to_physical(np.tanh(self.loc(observation)), self.action_low, self.action_high,
                                          self.action_prior, self.action_prior_map)
        return np.clip(action, self.action_low, self.action_high)

    def __repr__(self):
        return (f"Policy(task_name={self.task_name!r}, obs_dim={self.obs_dim}, action_dim={self.action_dim}, "
                f"step={self.step}, path={self.path!r})")


def policy_data(*, task_name, obs_dim, action_dim, observation_keys, action_low, action_high, actor_mlp,
                hidden_sizes, activation, config, step, prior=None, prior_map: str = action_prior.PIECEWISE) -> dict:
    """The dict that a policy.pt holds (tensors and plain data only); `prior` None is the box prior, `prior_map`
    how the agent's [-1, 1] maps around it (`action_prior.PRIOR_MAPS`; a file without one maps piecewise). Its
    "versions" are the installed mujoco / dm-control, the physics the file's numbers come from."""
    extra = {} if prior is None else {"action_prior": [float(v) for v in np.asarray(prior).ravel()],
                                      "action_prior_map": action_prior.check_map(prior_map)}
    return {**extra,
        "format": POLICY_FORMAT, "version": POLICY_VERSION, "task_name": str(task_name), "step": int(step),
        "obs_dim": int(obs_dim), "action_dim": int(action_dim), "observation_keys": [str(k) for k in observation_keys],
        "action_low": [float(v) for v in np.asarray(action_low).ravel()],
        "action_high": [float(v) for v in np.asarray(action_high).ravel()],
        "hidden_sizes": [int(h) for h in hidden_sizes], "activation": str(activation),
        "layers": mlp_layers(actor_mlp), "config": config, "versions": versions_lib.physics_versions(),
    }


def recorded_versions(data: Mapping[str, Any], path: Optional[str] = None) -> Optional[dict]:
    """The mujoco / dm-control versions a policy file records: its "versions", else its config's (every file
    `laelaps_dmc.train` wrote), else those of the config.json next to `path`; None when none of them has any."""
    config = data.get("config")
    for entry in (data.get("versions"), config.get("versions") if isinstance(config, Mapping) else None):
        found = versions_lib.recorded_physics_versions(entry)
        if found is not None:
            return found
    if path is None or not os.path.isfile(path):
        return None
    config_path = os.path.join(os.path.dirname(os.path.abspath(path)), "config.json")
    try:
        with open(config_path) as f:
            saved = json.load(f)
    except (OSError, ValueError):  # no (readable) config.json: nothing recorded, no warning
        return None
    return versions_lib.recorded_physics_versions(saved.get("versions")) if isinstance(saved, dict) else None


def load_policy(path, device="cpu") -> Policy:
    """Loads `policy.pt` (weights_only: tensors and plain data only). Raises FileNotFoundError / ValueError."""
    path = os.fspath(path)
    if os.path.isdir(path):
        hint = " (it holds a policy.pt: give that file)" if os.path.isfile(os.path.join(path, "policy.pt")) else ""
        raise FileNotFoundError(f"policy path {path} is a directory, not a policy file{hint}")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"policy file {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, not a torch file, or a pickle that is more than tensors and plain data
        raise ValueError(f"policy file {path} is corrupt, truncated or not a laelaps_dmc policy: "
                         f"{type(e).__name__}: {e}") from None
    if not isinstance(data, dict) or data.get("format") != POLICY_FORMAT:
        raise ValueError(f"{path} is not a laelaps_dmc policy file (format {POLICY_FORMAT!r}); a checkpoint.pt is "
                         "not a policy file, use the policy.pt next to it")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise ValueError(f"policy file {path} lacks {missing}")
    if int(data["version"]) > POLICY_VERSION:
        raise ValueError(f"policy file {path} has version {data['version']}; this laelaps_dmc reads <= "
                         f"{POLICY_VERSION}")
    policy = Policy(data, device=device, path=path)
    if evaluated_versions(path) != versions_lib.physics_versions():  # numbers beside it made on this stack: no doubt
        versions_lib.version_mismatch_warning(policy.versions, path)
    return policy


#: The evaluation files a policy's numbers are kept in, beside it (agents/<task>/, a tool's --output_dir).
EVALUATION_FILES = ("evaluation.json", "report.json")


def evaluated_versions(path) -> Optional[dict]:
    """The mujoco / dm-control versions of the evaluation beside policy file `path` that scored it
    (`EVALUATION_FILES`, the entry whose "policy" names this file's name), None when there is none or it records none.

    A policy trained with one MuJoCo and re-evaluated with the installed one (as the dependency drift check does
    before the pins move) has numbers that hold for the installed stack, so `load_policy` does not warn about it."""
    folder, name = os.path.split(os.path.abspath(os.fspath(path)))
    for filename in EVALUATION_FILES:
        try:
            with open(os.path.join(folder, filename)) as f:
                entries = json.load(f)
        except (OSError, ValueError):
            continue
        for entry in entries if isinstance(entries, list) else []:
            if isinstance(entry, Mapping) and os.path.basename(str(entry.get("policy", ""))) == name:
                found = versions_lib.recorded_physics_versions(entry.get("versions"))
                if found is not None:
                    return found
    return None


# ------------------------------------------------------------------------------------------- policies by name

#: A policy as the tools use it: dm_env observation dict -> action (12,) in metres.
PolicyFn = Callable[[Mapping[str, np.ndarray]], np.ndarray]
NAMED_POLICIES = ("nominal", "random")


def nominal_policy(env) -> PolicyFn:
    """The task's constant trotting action (`env.task.nominal_action`)."""
    action = np.array(env.task.nominal_action, dtype=float)
    return lambda observation: action


def random_policy(env, seed: Optional[int] = None) -> PolicyFn:
    """Uniform random actions within `env.action_spec()`, from its own seeded generator."""
    spec = env.action_spec()
    rng = np.random.default_rng(seed)
    low, high = np.asarray(spec.minimum, dtype=float), np.asarray(spec.maximum, dtype=float)
    return lambda observation: rng.uniform(low, high)


def make_policy(spec, env, seed: Optional[int] = None) -> PolicyFn:
    """A policy from `spec`: "nominal", "random" (seeded by `seed`), `constant:PATH.json`, a policy.pt path, or a
    callable.

    Raises FileNotFoundError / ValueError naming the bad spec.
    """
    if callable(spec):
        return spec
    if spec == "nominal":
        return nominal_policy(env)
    if spec == "random":
        return random_policy(env, seed)
    if isinstance(spec, str) and spec.startswith(CONSTANT_PREFIX):
        return constant_policy(spec[len(CONSTANT_PREFIX):], env)
    if isinstance(spec, (str, os.PathLike)) and os.fspath(spec).endswith(ONNX_SUFFIX):
        return onnx_policy(os.fspath(spec), env)
    policy = load_policy(spec)
    check_interface(policy, env.task.config, os.fspath(spec))
    size = int(np.prod(env.action_spec().shape))
    if policy.action_dim != size:  # e.g. a gains policy on a task without the gains
        raise ValueError(f"policy {os.fspath(spec)} acts with {policy.action_dim} numbers, this task takes {size} "
                         f"(it was trained on {policy.task_name!r})")
    return policy


#: Task arguments that fix how a policy meets its task rather than the world it acts in: the action's layout
#: (`leg_groups`, `gains_in_action`, and `phase_gains` with the gains), the agent step (`control_timestep`), how
#: each new action takes over from the last (`action_blend`: the set-points ramped along that many seconds) and the
#: observation (eq. 11's `history` of frames every `observation_period`, the optional `step_progress` and
#: `observe_last_action`). A policy trained with one value acts wrongly under another, silently where the sizes
#: still match (an agent step of 0.1 s run at 0.5 s, a policy that changes its gains every step run without the
#: ramp it learned with), so it runs only where its training task's values hold.
INTERFACE_KWARGS = ("leg_groups", "gains_in_action", "phase_gains", "control_timestep", "action_blend", "history",
                    "observation_period", "step_progress", "observe_last_action")
#: The `INTERFACE_KWARGS` that shape the action: what a constant gait brings to a task (it has no observation).
ACTION_INTERFACE_KWARGS = ("leg_groups", "gains_in_action", "phase_gains")


def interface(trained_task_kwargs: Optional[Mapping], task_name: Optional[str] = None) -> Dict:
    """Every `INTERFACE_KWARGS` value of a training run on `task_name` with task arguments `trained_task_kwargs`
    (the ones the task's name fixes, `suite.task_defaults`, e.g. the gains of trot_energy_gains; else `TaskConfig`'s
    default where it gave none): what `export` writes into an ONNX file for the robot."""
    from laelaps_dmc.env import suite
    from laelaps_dmc.env.config import TaskConfig
    fixed = suite.task_defaults(task_name) if task_name in suite.TASKS_BY_DOMAIN[suite.DOMAIN] else {}
    default, given = TaskConfig(), {**dict(trained_task_kwargs or {}), **fixed}
    return {k: given.get(k, getattr(default, k)) for k in INTERFACE_KWARGS}


def _trained_interface(spec) -> Optional[Dict]:
    """`interface` of the policy `spec` (a `Policy`, a policy.pt, or an .onnx that `export` wrote); None for the
    constant and named policies and for an .onnx exported before the file recorded it."""
    if is_policy_file(spec):
        spec = load_policy(spec)
    if isinstance(spec, Policy):
        return interface(spec.config.get("task_kwargs"), spec.task_name)
    if isinstance(spec, (str, os.PathLike)) and os.fspath(spec).endswith(ONNX_SUFFIX):
        text = _onnx_session(os.fspath(spec)).get_modelmeta().custom_metadata_map.get("interface")
        return {k: v for k, v in json.loads(text).items() if k in INTERFACE_KWARGS} if text else None
    return None


def interface_kwargs(spec) -> Dict:
    """The `INTERFACE_KWARGS` the policy `spec` was trained with where they differ from `TaskConfig`'s defaults: the
    task arguments it needs to act as trained. For a `constant:PATH.json` gait the `ACTION_INTERFACE_KWARGS` of the
    task it was tuned on (the file's "task" and tune_gait's "search" "task_kwargs"), e.g. the gains of a gait tuned
    on trot_energy_gains; {} for the named policies and a file that records no task."""
    from laelaps_dmc.env.config import TaskConfig
    default = TaskConfig()
    trained = _trained_interface(spec)
    if trained is None and isinstance(spec, str) and spec.startswith(CONSTANT_PREFIX):
        trained = {k: v for k, v in _constant_interface(spec[len(CONSTANT_PREFIX):]).items()
                   if k in ACTION_INTERFACE_KWARGS}
    return {k: v for k, v in (trained or {}).items() if not _same(v, getattr(default, k))}


def _constant_interface(path) -> Dict:
    """`interface` of the task a constant gait JSON records (its "task", tune_gait's "search" "task_kwargs"); {} when
    it records none or cannot be read (`constant_policy` reports a bad file)."""
    try:
        with open(path) as f:
            data = json.load(f)
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict) or not isinstance(data.get("task"), str):
        return {}
    search = data.get("search") if isinstance(data.get("search"), dict) else {}
    kwargs = search.get("task_kwargs") if isinstance(search.get("task_kwargs"), dict) else {}
    return interface(kwargs, data["task"])


def check_interface(spec, config, label: str) -> None:
    """ValueError naming every `INTERFACE_KWARGS` value of the task `config` (a `TaskConfig`) that differs from the
    one the policy `spec` was trained with, and the task arguments that give the trained ones. Nothing to check for
    the constant and named policies (they act the same at any agent step)."""
    trained = _trained_interface(spec)
    if trained is None:
        return
    wrong = {k: (v, getattr(config, k)) for k, v in trained.items() if not _same(v, getattr(config, k))}
    if wrong:
        detail = ", ".join(f"{k}={task!r} (trained with {was!r})" for k, (was, task) in wrong.items())
        raise ValueError(f"policy {label} does not fit this task: {detail}; pass the task arguments "
                         f"{json.dumps({k: was for k, (was, _) in wrong.items()})}")


def _same(a, b) -> bool:
    if isinstance(a, (int, float)) and not isinstance(a, bool) and isinstance(b, (int, float)) \
            and not isinstance(b, bool):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


# ---------------------------------------------------------------------------------------- constant:PATH.json

#: `constant:PATH.json`: a JSON file whose "action" holds the 12 numbers of one constant action (eq. 10), such as
#: `python -m laelaps_dmc.tune_gait`'s output.
CONSTANT_PREFIX = "constant:"


def constant_policy(path, env) -> PolicyFn:
    """The constant action of the JSON file `path` (see `load_constant_action`), checked against `env`'s bounds."""
    spec = env.action_spec()
    action = load_constant_action(path, spec.minimum, spec.maximum)
    return lambda observation: action


#: A policy exported by `python -m laelaps_dmc.export` (run in onnxruntime, as on the robot).
ONNX_SUFFIX = ".onnx"


def _onnx_session(path: str):
    try:
        import onnxruntime as ort
    except ImportError:
        raise ValueError(f"policy {path!r}: running an ONNX policy needs onnxruntime (pip install -e \".[onnx]\")") \
            from None
    if not os.path.isfile(path):
        raise FileNotFoundError(f"ONNX policy {path} does not exist")
    try:
        return ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own exception types for a file it cannot read
        raise ValueError(f"ONNX policy {path}: onnxruntime cannot load it ({e})") from None


def onnx_policy(path: str, env) -> PolicyFn:
    """The exported actor of `path` in onnxruntime: the flat eq. (11) observation in, the action [m] out (float32
    inside, as on the robot), clipped to `env`'s bounds like a policy.pt's."""
    check_interface(path, env.task.config, path)
    session = _onnx_session(path)
    spec = env.action_spec()
    inputs, outputs = session.get_inputs()[0], session.get_outputs()[0]
    obs_dim = flatten_observation({k: np.zeros(v.shape) for k, v in env.observation_spec().items()}).shape[0]
    if inputs.shape[-1] != obs_dim or outputs.shape[-1] != spec.shape[0]:
        raise ValueError(f"ONNX policy {path}: maps {inputs.shape[-1]} observations to {outputs.shape[-1]} actions; "
                         f"this task has {obs_dim} and {spec.shape[0]}")
    name = inputs.name

    def act(observation):
        flat = flatten_observation(observation)[None].astype(np.float32)
        action = session.run(None, {name: flat})[0][0].astype(np.float64)
        return np.clip(action, spec.minimum, spec.maximum)
    return act


def is_policy_file(spec) -> bool:
    """Whether `spec` names a policy.pt (not "nominal", "random", a callable, `constant:PATH.json` or an .onnx)."""
    if callable(spec) or not isinstance(spec, (str, os.PathLike)):
        return False
    spec = os.fspath(spec)
    return bool(spec) and spec not in NAMED_POLICIES and not spec.startswith(CONSTANT_PREFIX) \
        and not spec.endswith(ONNX_SUFFIX)


def check_policy_spec(spec, lower=None, upper=None) -> None:
    """Checks that `spec` names a loadable policy, without running anything.

    "nominal", "random" and callables are always valid; `constant:PATH.json` must load and pass
    `load_constant_action` (with the bounds `lower`, `upper` when given); anything else must be a loadable policy.pt.

    Raises:
      FileNotFoundError, ValueError: naming the spec and what is wrong with it.
    """
    if callable(spec) or spec in NAMED_POLICIES:
        return
    if not isinstance(spec, (str, os.PathLike)) or not os.fspath(spec):
        raise ValueError(f"policy {spec!r}: expected one of {list(NAMED_POLICIES)}, {CONSTANT_PREFIX}PATH.json or the "
                         "path of a policy.pt")
    spec = os.fspath(spec)
    if spec.startswith(CONSTANT_PREFIX):
        load_constant_action(spec[len(CONSTANT_PREFIX):], lower, upper)
    elif spec.endswith(ONNX_SUFFIX):
        _onnx_session(spec)
    else:
        load_policy(spec)
