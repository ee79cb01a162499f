"""Every typed configuration in one place, as TorchRL's sota-implementations group theirs:

  * `TaskConfig`    - the task: reward and weights, rates, gait, PV gains, goal and termination (suite task_kwargs;
                      defined in `laelaps_dmc.env.config`);
  * `LearnerConfig` - the learner's hyper-parameters (SAC, the paper's settings by default);
  * `RunConfig`     - one training run: task, seed, budget, workers, evaluation, checkpoints, device, and the
                      learner's configuration (both in `laelaps_dmc.learning.config`), and `PRESETS`.

The packages import the module of their own layer; users and the commands import this one.
"""

from laelaps_dmc.env.config import TaskConfig, field_docs  # noqa: F401
from laelaps_dmc.learning.config import *  # noqa: F401,F403
from laelaps_dmc.learning.config import (BACKENDS, CONFIG_VERSION, DEFAULT_PRESET, FRAMES_PER_BATCH,  # noqa: F401
                                         IDENTITY_FIELDS,
                                         KEEP_BEST, LEARNER_FIELDS, PRESETS, RUN_FIELDS, LearnerConfig, RunConfig,
                                         default_frames_per_batch, differences, flat_fields, load_run_config)
