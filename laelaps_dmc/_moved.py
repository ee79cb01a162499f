"""Module paths of the flat layout before the layer packages, kept for one release (0.2 removes them).

`import laelaps_dmc.tasks` (or `from laelaps_dmc.policy import load_policy`) still works: the old name is bound to the
module at its new path, with a DeprecationWarning that names the new path. `install()` puts the finder that does
this on `sys.meta_path`; `laelaps_dmc/__init__.py` calls it.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

#: Old module (under laelaps_dmc.) -> its new path.
MOVED = {
    **{m: f"laelaps_dmc.control.{m}" for m in ("planner", "kinematics", "controller", "energy", "drivetrain")},
    **{m: f"laelaps_dmc.env.{m}" for m in ("robot", "arenas", "scene", "tasks", "rewards", "metrics",
                                             "observations", "randomization", "environment")},
    **{m: f"laelaps_dmc.learning.{m}" for m in ("agent", "learners", "torchrl_env", "checkpoints", "run_log",
                                                  "policy", "action_prior")},
    "mjx_torchrl": "laelaps_dmc.mjx.torchrl_env",
}


class _Alias(importlib.abc.Loader):
    def __init__(self, new: str):
        self.new = new

    def create_module(self, spec):
        warnings.warn(f"{spec.name} moved to {self.new}; the old path goes in the next release",
                      DeprecationWarning, stacklevel=2)
        return importlib.import_module(self.new)

    def exec_module(self, module):  # the module at the new path is already executed
        pass


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        prefix, _, name = fullname.partition(".")
        if prefix != "laelaps_dmc" or name not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, _Alias(MOVED[name]))


def install() -> None:
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
