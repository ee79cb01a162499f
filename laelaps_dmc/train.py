r"""Trains a learner (SAC by default, the paper's settings) on a Laelaps trotting task: `python -m laelaps_dmc.train`.

    python -m laelaps_dmc.train                                    # trot_energy, SAC, the paper's settings
    python -m laelaps_dmc.train --task trot --seed 1 --logdir runs/trot_s1
    python -m laelaps_dmc.train --logdir runs/trot_s1 --resume     # continue a killed run
    python -m laelaps_dmc.train --logdir runs/trot_s1 --resume --resume_without_replay   # ... whose replay_buffer/ is gone

Every flag is a field of `laelaps_dmc.config.RunConfig` or `LearnerConfig`, with the field's docstring as its help.
--resume warns in one line when config.json's mujoco / dm-control versions are not the installed ones.

Outputs under --logdir:
  config.json     the RunConfig (config_version 2), library versions, git commit, the resumes
  metrics.csv     one row per episode, per update block, per evaluation and per resume (`laelaps_dmc.learning.run_log`)
  events.*        TensorBoard scalars, only when `tensorboard` is installed
  checkpoint.pt   the learner's state, counters, RNG states and the replay buffer's state (`laelaps_dmc.learning.checkpoints`),
                  written atomically
  policy.pt       the actor alone, for `laelaps_dmc.load_policy`, with the mujoco / dm-control versions it ran with
  best_policy.pt  the actor of the best evaluation so far by --keep_best (same format, plus its "evaluation")
  replay_buffer/  the memory-mapped replay storage

Defaults, their sources and the checkpoint format: BUILD_NOTES.md, "Training".
"""

from __future__ import annotations

from absl import flags

from laelaps_dmc import cli
from laelaps_dmc.config import LearnerConfig, RunConfig
from laelaps_dmc.learning import checkpoints
from laelaps_dmc.learning.checkpoints import CheckpointError
from laelaps_dmc.training import flags as flags_lib
from laelaps_dmc.training.best import BEST_EVAL_KEYS, evaluation_score
from laelaps_dmc.training.build import env_arguments
from laelaps_dmc.training.flags import TASKS, algorithm_defaults, config_from_flags
from laelaps_dmc.training.logdir import (BEST_POLICY_FILE, CHECKPOINT_FILE, CONFIG_FILE, POLICY_FILE, REPLAY_DIR,
                                        check_logdir, resolve_logdir)
from laelaps_dmc.training.loop import train
from laelaps_dmc.training.run import Run, evaluate

# The command and the names its callers use (sweep, benchmarks, tests); the code is in `laelaps_dmc.training`, one
# concept per module. This docstring stays whole here: --help prints it.
__all__ = ["BEST_EVAL_KEYS", "BEST_POLICY_FILE", "CHECKPOINT_FILE", "CONFIG_FILE", "CheckpointError", "LearnerConfig",
           "POLICY_FILE", "REPLAY_DIR", "Run", "RunConfig", "TASKS", "TrainError", "algorithm_defaults",
           "check_checkpoint", "check_logdir", "config_from_flags", "define_flags", "env_arguments", "evaluate",
           "evaluation_score", "load_checkpoint", "resolve_logdir", "run", "train"]

#: Kept for callers of the earlier API: the checkpoint helpers live in `laelaps_dmc.learning.checkpoints`.
TrainError = CheckpointError
load_checkpoint, check_checkpoint = checkpoints.load_checkpoint, checkpoints.check_checkpoint


def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    flags_lib.define_flags(fv)
    # absl files each flag under the module that defined it (training/flags.py) and --help lists the key flags of
    # the main module: declare them key flags of this one too.
    flags.adopt_module_key_flags(flags_lib, flag_values=fv)


def run(f: flags.FlagValues):
    """The tool on parsed flag values `f`."""
    cfg, explicit = config_from_flags(f)
    train(cfg, resume=f.resume, explicit=explicit, without_replay=f.resume_without_replay)


if __name__ == "__main__":
    cli.run_tool(define_flags, run)
