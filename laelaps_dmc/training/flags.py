"""The flags of `python -m laelaps_dmc.train`: one per `RunConfig` / `LearnerConfig` field, with the field's
docstring as its help, and the `RunConfig` they make.

Explicit flags win over --preset, the preset over the algorithm's own defaults (`learners.LEARNERS[algo].DEFAULTS`),
those over the dataclass's.
"""

from __future__ import annotations

from typing import Any, Dict

from absl import flags

from laelaps_dmc import cli, config as config_lib, suite
from laelaps_dmc.config import LearnerConfig, RunConfig
from laelaps_dmc.learning.action_prior import PRIOR_MAPS

TASKS = suite.TASKS_BY_DOMAIN[suite.DOMAIN]

_LOWER_BOUNDS = {"total_steps": 1, "num_workers": 1, "frames_per_batch": 1, "eval_every": 0, "eval_episodes": 1,
                 "checkpoint_every": 1, "torch_threads": 0, "buffer_size": 1, "batch_size": 1, "learning_starts": 0,
                 "lr": 0.0, "actor_lr": 0.0, "utd_ratio": 0.0, "alpha_init": 0.0, "eval_every_seconds": 0.0,
                 "max_train_seconds": 0.0, "num_envs": 1, "keep_best_max_yaw": 0.0,
                 "torque_limit_termination": 0.0, "torque_limit_termination_start": 0}
_ENUMS = {"task": TASKS, "activation": ("relu", "tanh", "elu"), "preset": ("",) + tuple(config_lib.PRESETS),
          "backend": config_lib.BACKENDS, "keep_best": config_lib.KEEP_BEST, "prior_map": PRIOR_MAPS}
_JSON_FIELDS = ("task_kwargs", "environment_kwargs")


def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    from laelaps_dmc.learning.learners import LEARNERS
    _ENUMS["algo"] = tuple(LEARNERS)
    docs = {**config_lib.field_docs(RunConfig), **config_lib.field_docs(LearnerConfig)}
    defaults = config_lib.flat_fields(RunConfig())
    for name in config_lib.RUN_FIELDS + config_lib.LEARNER_FIELDS:
        default, doc = defaults[name], docs[name]
        if name == "preset":  # the command's default is the best measured configuration, not the paper's
            default = config_lib.DEFAULT_PRESET
            doc += (f" Default: {config_lib.DEFAULT_PRESET} (config.PRESETS: "
                    f"{config_lib.PRESETS[config_lib.DEFAULT_PRESET]}); paper: the paper's SAC.")
        if name in _ENUMS:
            flags.DEFINE_enum(name, default, list(_ENUMS[name]), doc, flag_values=fv)
        elif name in _JSON_FIELDS:
            flags.DEFINE_string(name, "{}", doc + " A JSON object, e.g. '{\"time_limit\": 5.0}'.", flag_values=fv)
        elif name == "logdir":
            flags.DEFINE_string(name, None, doc, flag_values=fv)
        elif name == "target_entropy":
            flags.DEFINE_float(name, None, doc, flag_values=fv)
        elif name in ("hidden_sizes", "critic_hidden_sizes"):
            flags.DEFINE_list(name, [str(h) for h in default], doc, flag_values=fv)
        elif isinstance(default, bool):
            flags.DEFINE_bool(name, default, doc, flag_values=fv)
        elif isinstance(default, int):
            flags.DEFINE_integer(name, default, doc, lower_bound=_LOWER_BOUNDS.get(name), flag_values=fv)
        elif isinstance(default, float):
            flags.DEFINE_float(name, default, doc, lower_bound=_LOWER_BOUNDS.get(name), flag_values=fv)
        else:
            flags.DEFINE_string(name, default, doc, flag_values=fv)
    flags.DEFINE_bool("resume", False, "Continue the run in --logdir from its checkpoint.pt; fails if there is none.",
                      flag_values=fv)
    flags.DEFINE_bool("resume_without_replay", False,
                      "With --resume, for a run whose replay_buffer/ is gone (carried to another machine by its "
                      "checkpoint.pt, config.json and metrics.csv): restore the learner, counters, curriculum level "
                      "and best actor, start the replay buffer empty and take no gradient step until the restored "
                      "policy has refilled max(learning_starts, batch_size) rows.", flag_values=fv)


def config_from_flags(fv: flags.FlagValues = flags.FLAGS):
    """(RunConfig, explicitly given field names) from the parsed flags."""
    values: Dict[str, Any] = {name: fv[name].value for name in config_lib.RUN_FIELDS + config_lib.LEARNER_FIELDS}
    values["hidden_sizes"] = cli.int_list("hidden_sizes", fv.hidden_sizes)
    values["critic_hidden_sizes"] = cli.int_list("critic_hidden_sizes", fv.critic_hidden_sizes) \
        if fv.critic_hidden_sizes else ()
    for name in _JSON_FIELDS:
        values[name] = cli.json_dict(name, fv[name].value)
    values["logdir"] = fv.logdir or ""
    explicit = {name for name in values if fv[name].present}
    # Explicit flags win over the preset, the preset over the algorithm's own defaults, those over the dataclass's.
    chosen = config_lib.PRESETS.get(values["preset"], {})
    preset = {k: v for k, v in chosen.items() if k not in explicit}
    values.update(preset)
    for name in _JSON_FIELDS:  # a preset's task arguments stay unless the flag names them: explicit keys win
        if name in explicit and name in chosen:
            values[name] = {**chosen[name], **values[name]}
    algo = {k: v for k, v in algorithm_defaults(values["algo"], explicit).items() if k not in preset}
    values.update(algo)
    if "frames_per_batch" not in explicit | set(preset) | set(algo):
        # The default follows --num_workers / --num_envs, so that e.g. --backend mjx --num_envs 4 needs no more flags.
        values["frames_per_batch"] = config_lib.default_frames_per_batch(values["backend"], values["num_workers"],
                                                                         values["num_envs"])
    learner = LearnerConfig(**{k: values.pop(k) for k in config_lib.LEARNER_FIELDS})
    return RunConfig(learner=learner, **values), explicit


def algorithm_defaults(algo: str, explicit) -> Dict[str, Any]:
    """The algorithm's own defaults (`learners.LEARNERS[algo].DEFAULTS`) for the fields not given explicitly."""
    from laelaps_dmc.learning.learners import LEARNERS
    return {k: v for k, v in LEARNERS[algo].DEFAULTS.items() if k not in explicit}
