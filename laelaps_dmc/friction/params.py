"""The identified friction as model parameters: a drivetrain JSON file that the model and the suite load.

`identified_drivetrain` puts a fit's f1 into the joint type's `viscous_friction` (MJCF `damping`) [N m s/rad] and f2
into its `coulomb_friction` (MJCF `frictionloss`) [N m], refusing negative values. `write_params` writes the result
as the file that `Laelaps(drivetrain=...)` / `suite.load(..., task_kwargs={"drivetrain": ...})` accept, with the fit
records beside it; runs of the hip and the knee into one file accumulate.
"""

from __future__ import annotations

import json
import os
from typing import Optional

from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc.friction.fit import FrictionFit
from laelaps_dmc.friction.measurements import FrictionDataError


def identified_drivetrain(fit: FrictionFit, joint: str,
                          base: drivetrain_lib.DrivetrainSpec = None) -> drivetrain_lib.Drivetrain:
    """`base` with the joint type's viscous_friction = f1 and coulomb_friction = f2."""
    for name, value in (("f1 (viscous)", fit.f1), ("f2 (Coulomb)", fit.f2)):
        if value < 0:
            raise FrictionDataError(
                f"identified {name} = {value:.4g} is negative, which no passive friction can be; check the current "
                f"sign convention (--abs_current), the torque constant and the data before using it in the model")
    return drivetrain_lib.load_drivetrain(base).replace(
        {joint: {"viscous_friction": fit.f1, "coulomb_friction": fit.f2}})


def write_params(path: str, fit: FrictionFit, joint: str, base: drivetrain_lib.DrivetrainSpec = None,
                 source: Optional[str] = None) -> drivetrain_lib.Drivetrain:
    """Writes `{"hip": {...}, "knee": {...}, "fit": {joint: {...}}}` for `load_drivetrain` / the suite.

    If `path` already exists and holds a drivetrain JSON, it is the base (so a hip run and a knee run into the same
    file accumulate) and its "fit" records of other joints are kept; otherwise `base` (None: package defaults).
    """
    fits = {}
    if os.path.isfile(path):
        with open(path) as f:
            try:
                existing = json.load(f)
            except json.JSONDecodeError as e:
                raise FrictionDataError(f"{path} exists but is not valid JSON ({e}); not overwriting it") from None
        base = path
        if isinstance(existing, dict) and isinstance(existing.get("fit"), dict):
            fits = dict(existing["fit"])
    drivetrain = identified_drivetrain(fit, joint, base)
    record = fit.to_dict()
    if source is not None:
        record["source"] = source
    fits[joint] = record
    data = drivetrain.to_dict()
    data["fit"] = fits
    with open(path, "w") as f:
        json.dump(data, f, indent=2)
    return drivetrain
