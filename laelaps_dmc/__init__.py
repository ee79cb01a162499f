"""laelaps_dmc: Laelaps II energy-efficient trotting as a dm_control composer task suite, with a TorchRL SAC agent."""

import os as _os

# Rendering needs no display: EGL (Mesa llvmpipe) works headless; dm_control would otherwise pick glfw and fail.
_os.environ.setdefault("MUJOCO_GL", "egl")

from laelaps_dmc.control.drivetrain import ActuationUnit, Drivetrain, load_drivetrain  # noqa: E402
from laelaps_dmc.env.robot import LEGS, Laelaps  # noqa: E402
from laelaps_dmc.env.arenas import Floor, Treadmill  # noqa: E402

import warnings as _warnings  # noqa: E402

# torchrl 0.15 warns about its own built-in weight-updater classes while it imports them (class creation inside
# torchrl.collectors), whatever the caller uses, and dm_control's composer (imported above) shows every
# DeprecationWarning ('always'): four lines at every training start. Filtered here, after composer's filter, so
# that this one message is hidden and every other deprecation still shows.
_warnings.filterwarnings("ignore", message=r"Creating \w+ which inherits from WeightUpdaterBase is deprecated",
                         category=DeprecationWarning)

__version__ = "0.1.0"


def load_policy(path, device="cpu"):
    """Loads a trained policy file (`policy.pt`) as a callable observation -> action; see `laelaps_dmc.learning.policy`."""
    from laelaps_dmc.learning.policy import load_policy as _load
    return _load(path, device=device)


from laelaps_dmc import _moved  # noqa: E402

_moved.install()  # the flat layout's module paths, for one release

__all__ = ["ActuationUnit", "Drivetrain", "Floor", "LEGS", "Laelaps", "Treadmill", "load_drivetrain", "load_policy"]

from laelaps_dmc import gymnasium_envs as _gymnasium_envs  # noqa: E402,F401  (last: gymnasium ids, if installed)
