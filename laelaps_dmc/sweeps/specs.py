"""The grid: one trial specification per (task, w_en, seed).

Each trial is `laelaps_dmc.train.train` with the `RunConfig` that `python -m laelaps_dmc.train --task T --seed S
--algo A --preset P --task_kwargs ... --total_steps N --logdir DIR/trials/<task>_<algo>_seed<S>_wen<w>` would build:
the flags are parsed with train's own flag definitions, so presets and the algorithm's own defaults apply exactly as
on the command line. --w_en values go into task_kwargs["w_en"]; without --w_en the task's own w_en applies and names
the trial. Every trial's configuration, and every distinct task, is built before Ray starts, so a bad value fails as
one line naming the flag.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, List, Optional, Sequence

from absl import flags

from laelaps_dmc import cli, suite
from laelaps_dmc.env import rewards
from laelaps_dmc.sweeps import state


def uses_w_en(task: str) -> bool:
    """Whether the task's reward has the energy term that w_en weights (probed on one step record)."""
    reward = rewards.get(suite.task_config(task).reward)
    step = rewards.StepRecord(e_act=1.0, e_el=1.0, dx=0.1, dx_ep=1.0, weight=400.0)
    return reward(step, rewards.RewardWeights(w_en=0.0))[0] != reward(step, rewards.RewardWeights(w_en=1.0))[0]


def trial_name(task: str, algo: str, seed: int, w_en: float) -> str:
    """`trot_energy_sac_seed0_wen0.0003`: the trial's directory under DIR/trials."""
    return f"{task}_{algo}_seed{seed}_wen{format(w_en, 'g')}"


def _flag_value(value) -> str:
    """A plain value as a train command-line value: lists comma-separated, dicts as JSON, bools true/false."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return ",".join(str(v) for v in value)
    if isinstance(value, dict):
        return json.dumps(value)
    return str(value)


def train_argv(task: str, seed: int, total_steps: int, logdir: str, task_kwargs: Dict[str, Any],
               algo: Optional[str], preset: Optional[str], run_kwargs: Dict[str, Any], threads: int) -> List[str]:
    """The `python -m laelaps_dmc.train` flags of one trial (without the program name)."""
    argv = [f"--task={task}", f"--seed={seed}", f"--total_steps={total_steps}", f"--logdir={logdir}",
            f"--task_kwargs={json.dumps(task_kwargs, sort_keys=True)}", "--progress=false"]
    argv += [f"--algo={algo}"] if algo else []
    # No preset is none, the paper's SAC (train's own default is config.DEFAULT_PRESET): the sweeps' rows keep it.
    argv += [f"--preset={preset or ''}"]
    run_kwargs = {"torch_threads": threads, **run_kwargs}
    return argv + [f"--{k}={_flag_value(v)}" for k, v in sorted(run_kwargs.items())]


def trial_config(argv: Sequence[str]):
    """(RunConfig, explicitly given field names) exactly as `python -m laelaps_dmc.train` builds them from `argv`:
    presets and the algorithm's own defaults included."""
    from laelaps_dmc import train
    fv = flags.FlagValues()
    train.define_flags(fv)
    try:
        fv(["train", *argv])
    except flags.Error as e:
        raise cli.FlagError(f"a trial's train flags are refused ({e}); check --run_kwargs, --algo and --preset") \
            from None
    return train.config_from_flags(fv)


def make_specs(s: Dict[str, Any], logdir: str) -> List[Dict[str, Any]]:
    """One spec per (task, w_en, seed), in that order: name, train flags, evaluation settings, labels.

    `s` holds the checked settings (`laelaps_dmc.sweep.check_settings`). Every trial's configuration is built here,
    so a bad value fails before Ray starts.
    """
    specs, names = [], set()
    for task in s["tasks"]:
        for w_en in s["w_en"] or [None]:
            task_kwargs = dict(s["task_kwargs"], **({} if w_en is None else {"w_en": w_en}))
            try:  # the whole task (arena and robot arguments too), as train builds it
                w_eff = suite.build_task(task, **task_kwargs).config.weights.w_en
            except (TypeError, ValueError) as e:
                raise cli.FlagError(f"--task_kwargs={json.dumps(task_kwargs)} for task {task!r}: {e}") from None
            for seed in s["seeds"]:
                probe = train_argv(task, seed, s["total_steps"], "unused", task_kwargs, s["algo"], s["preset"],
                                   s["run_kwargs"], s["cpus_per_trial"])
                cfg, _ = trial_config(probe)
                name = trial_name(task, cfg.learner.algo, seed, w_eff)
                if name in names:
                    raise cli.FlagError(f"two trials would share the directory {name!r}; give each --tasks, --seeds "
                                        "and --w_en value once")
                names.add(name)
                trial_logdir = os.path.join(logdir, state.TRIALS_DIR, name)
                specs.append({
                    "name": name, "logdir": trial_logdir, "task": task, "algo": cfg.learner.algo,
                    "preset": cfg.preset, "seed": seed, "w_en": w_eff if uses_w_en(task) else None,
                    "total_steps": s["total_steps"], "eval_episodes": s["eval_episodes"], "eval_seed": s["eval_seed"],
                    "final_policy": s["final_policy"],
                    "train_argv": train_argv(task, seed, s["total_steps"], trial_logdir, task_kwargs, s["algo"],
                                             s["preset"], s["run_kwargs"], s["cpus_per_trial"]),
                    "cwd": os.getcwd()})
    return specs


def check_task_builds(specs: Sequence[Dict[str, Any]]) -> None:
    """Builds each distinct task once (bad arena / robot task_kwargs and action priors fail here, not in Ray)."""
    from laelaps_dmc import train
    seen = set()
    for spec in specs:
        cfg, _ = trial_config(spec["train_argv"])
        key = (cfg.task, json.dumps(cfg.task_kwargs, sort_keys=True), cfg.learner.action_prior)
        if key not in seen:
            seen.add(key)
            train.env_arguments(cfg)
