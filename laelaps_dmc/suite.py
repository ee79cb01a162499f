"""The public entry, as in dm_control.suite: `suite.load("laelaps", "trot_energy")`, `suite.ALL_TASKS`,
`suite.BENCHMARKING`, `suite.EXTRA_TASKS`.

The implementation lives with the environment layer (`laelaps_dmc.env.suite`); this name is the same module object,
so what a user sets on one (a registered task, a patched function in a test) holds for the other.
"""

import sys

from laelaps_dmc.env import suite as _suite

sys.modules[__name__] = _suite
