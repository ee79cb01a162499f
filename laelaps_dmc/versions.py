"""The physics libraries a policy or run was made with, against the installed ones: one warning line when they differ.

    from laelaps_dmc import versions
    versions.physics_versions()          # {"mujoco": "4.0.1", "dm-control": "1.0.52"}: installed
    versions.version_mismatch_warning(config["versions"], "runs/a/policy.pt")

A policy's numbers (distance, CoT, the evaluation files next to it) come from the simulation, so another MuJoCo or
dm_control can change them even with the same weights and seed. A recorded "versions" entry is the one config.json
keeps (`laelaps_dmc.train`) and policy.pt keeps (`laelaps_dmc.learning.policy.policy_data`): package name -> version string;
only mujoco and dm-control are compared (torch, numpy, ... do not change the physics).

The warning is a `VersionMismatchWarning` (a UserWarning): Python's default filter shows a message once per process,
and the tools (`laelaps_dmc.cli.run`) print it as one line, `python -m laelaps_dmc.<tool>: warning: <message>`.
"""

from __future__ import annotations

import warnings
from importlib import metadata
from typing import Any, Dict, Mapping, Optional

#: The packages whose versions decide the physics, in the order messages name them.
PHYSICS_PACKAGES = ("mujoco", "dm-control")


class VersionMismatchWarning(UserWarning):
    """A policy or run was made with another mujoco / dm-control than the installed one."""


def installed_version(package: str) -> Optional[str]:
    """The installed distribution's version string, None when it is not installed."""
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def physics_versions() -> Dict[str, Optional[str]]:
    """The installed {"mujoco": version, "dm-control": version} (None for a package that is not installed)."""
    return {name: installed_version(name) for name in PHYSICS_PACKAGES}


def recorded_physics_versions(entry: Any) -> Optional[Dict[str, str]]:
    """The mujoco / dm-control versions of a recorded "versions" entry; None when it records neither (or is not a
    mapping), so that a file without the entry gives no warning."""
    if not isinstance(entry, Mapping):
        return None
    out = {name: str(entry[name]) for name in PHYSICS_PACKAGES if entry.get(name) is not None}
    return out or None


def _describe(versions: Mapping[str, Optional[str]]) -> str:
    return " / ".join(f"{name} {versions.get(name) or 'not installed'}" for name in PHYSICS_PACKAGES
                      if name in versions)


def version_mismatch(recorded: Any, what: str) -> Optional[str]:
    """The one-line message when `recorded` (a "versions" entry) names another mujoco or dm-control version than the
    installed one; None when they match or nothing is recorded. Compares only the packages `recorded` names."""
    recorded = recorded_physics_versions(recorded)
    if recorded is None:
        return None
    installed = physics_versions()
    if all(installed[name] == version for name, version in recorded.items()):
        return None
    return (f"{what} was made with {_describe(recorded)}; installed: {_describe(installed)}: its numbers may not "
            "reproduce")


def version_mismatch_warning(recorded: Any, what: str, stacklevel: int = 1) -> Optional[str]:
    """Warns `version_mismatch(recorded, what)` as a VersionMismatchWarning when there is one; returns the message
    (None: no warning). `stacklevel` as in `warnings.warn`, counted from the caller (1: the line calling this), so a
    file loaded again from the same line warns once under Python's default filter."""
    message = version_mismatch(recorded, what)
    if message is not None:
        warnings.warn(message, VersionMismatchWarning, stacklevel=stacklevel + 1)
    return message
