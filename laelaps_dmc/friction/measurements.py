"""Test-stand measurements of one actuation unit (paper section 2.2): the samples, their CSV file, and eq. (1).

The paper ran each actuation unit at constant velocities (0-48 V at the motor terminals) and measured the motor
current and the joint velocity. One sample is one such reading: joint velocity qdot [rad/s], motor current i_m [A]
and, optionally, the terminal voltage [V]. The current becomes output torque with

    T = K_T i_m n                                   (1)

(K_T [N m/A], n = gearbox x belt from the drivetrain table). `read_csv` validates a file of samples in the format of
`CSV_HELP` and names the line and column of every problem; `write_csv` writes the same format.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import re
from typing import Iterable, Optional

import numpy as np

from laelaps_dmc.control import drivetrain as drivetrain_lib

#: Column names of the CSV, compared after `_column_key` (case and a unit suffix dropped).
VELOCITY_COLUMN = "joint_velocity"
CURRENT_COLUMN = "motor_current"
VOLTAGE_COLUMN = "voltage"
REQUIRED_COLUMNS = (VELOCITY_COLUMN, CURRENT_COLUMN)

#: The file format `read_csv` reads; `python -m laelaps_dmc.identify_friction --help` prints it.
CSV_HELP = f"""\
CSV columns (header row required, names case-insensitive, an optional unit suffix such as
"joint_velocity [rad/s]" is allowed, extra columns are ignored, blank lines and lines starting
with '#' are skipped):
  {VELOCITY_COLUMN:15s} joint (output-shaft) angular velocity [rad/s], signed; both directions needed
  {CURRENT_COLUMN:15s} motor current i_m [A], signed like the torque (positive current drives
                  positive velocity); use --abs_current if the meter logged magnitudes only
  {VOLTAGE_COLUMN:15s} (optional) motor terminal voltage [V]; carried along for the plot/records only
The current is converted to joint torque with T = K_T i_m n (eq. 1), K_T and n = gearbox x belt
from the drivetrain table of the chosen --joint (package defaults or --drivetrain JSON)."""


class FrictionDataError(ValueError):
    """The measurement data cannot be used for the fit; the message names the problem."""


@dataclasses.dataclass
class Samples:
    """Constant-velocity samples of one actuation unit."""

    velocity: np.ndarray                  # joint velocity [rad/s]
    current: np.ndarray                   # motor current [A]
    voltage: Optional[np.ndarray] = None  # motor terminal voltage [V], if recorded

    def __post_init__(self):
        self.velocity = np.asarray(self.velocity, dtype=float).reshape(-1)
        self.current = np.asarray(self.current, dtype=float).reshape(-1)
        if self.voltage is not None:
            self.voltage = np.asarray(self.voltage, dtype=float).reshape(-1)
        lengths = {len(self.velocity), len(self.current)} | ({len(self.voltage)} if self.voltage is not None else set())
        if len(lengths) != 1:
            raise FrictionDataError(f"velocity, current (and voltage) must have equal lengths, got {sorted(lengths)}")

    def __len__(self):
        return len(self.velocity)


def _column_key(name: str) -> str:
    """'Joint_Velocity [rad/s]' -> 'joint_velocity'."""
    return re.sub(r"\s*[\[(].*$", "", name.strip().lstrip("\ufeff")).strip().lower()


def read_csv(path: str, abs_current: bool = False) -> Samples:
    """Reads and validates a CSV of constant-velocity samples (format: `CSV_HELP`).

    Args:
      path: CSV file.
      abs_current: the current column holds magnitudes; its sign is taken from the velocity.

    Raises:
      FrictionDataError: missing file or columns, ragged rows, empty / non-numeric / non-finite cells, no data.
    """
    if not os.path.isfile(path):
        raise FrictionDataError(f"{path}: file does not exist")
    with open(path, newline="") as f:
        rows = [(lineno, row) for lineno, row in enumerate(csv.reader(f), start=1)
                if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")]
    if not rows:
        raise FrictionDataError(f"{path}: no header row (expected columns {list(REQUIRED_COLUMNS)})")
    header_line, header = rows[0]
    keys = [_column_key(c) for c in header]
    missing = [c for c in REQUIRED_COLUMNS if c not in keys]
    if missing:
        raise FrictionDataError(
            f"{path}: missing required column(s) {missing} in the header on line {header_line} "
            f"(found {[c.strip() for c in header]}); expected {VELOCITY_COLUMN} [rad/s], {CURRENT_COLUMN} [A] "
            f"and optionally {VOLTAGE_COLUMN} [V]")
    duplicated = sorted({k for k in keys if keys.count(k) > 1 and k in REQUIRED_COLUMNS + (VOLTAGE_COLUMN,)})
    if duplicated:
        raise FrictionDataError(f"{path}: column(s) {duplicated} appear more than once in the header")
    wanted = [c for c in REQUIRED_COLUMNS + (VOLTAGE_COLUMN,) if c in keys]
    index = {c: keys.index(c) for c in wanted}
    values = {c: [] for c in wanted}
    for lineno, row in rows[1:]:
        if len(row) != len(header):
            raise FrictionDataError(f"{path} line {lineno}: {len(row)} field(s), the header has {len(header)}")
        for c in wanted:
            cell = row[index[c]].strip()
            if not cell:
                raise FrictionDataError(f"{path} line {lineno}, column {c!r}: empty cell")
            try:
                value = float(cell)
            except ValueError:
                raise FrictionDataError(f"{path} line {lineno}, column {c!r}: {cell!r} is not a number") from None
            if not math.isfinite(value):
                raise FrictionDataError(f"{path} line {lineno}, column {c!r}: {cell!r} is not a finite number")
            values[c].append(value)
    if not values[VELOCITY_COLUMN]:
        raise FrictionDataError(f"{path}: header but no data rows")
    velocity = np.array(values[VELOCITY_COLUMN])
    current = np.array(values[CURRENT_COLUMN])
    if abs_current:
        current = np.abs(current) * np.sign(velocity)
    voltage = np.array(values[VOLTAGE_COLUMN]) if VOLTAGE_COLUMN in values else None
    return Samples(velocity, current, voltage)


def write_csv(path: str, samples: Samples, comments: Iterable[str] = ()) -> None:
    """Writes samples in the format `read_csv` reads; `comments` become leading '#' lines."""
    with open(path, "w", newline="") as f:
        for line in comments:
            f.write(f"# {line}\n")
        writer = csv.writer(f)
        columns = [VELOCITY_COLUMN, CURRENT_COLUMN] + ([VOLTAGE_COLUMN] if samples.voltage is not None else [])
        writer.writerow(columns)
        for i in range(len(samples)):
            row = [samples.velocity[i], samples.current[i]] + ([samples.voltage[i]] if samples.voltage is not None
                                                                 else [])
            writer.writerow([f"{v:.9g}" for v in row])


# --------------------------------------------------------------------------------------------------------------------
# Eq. (1): current <-> torque
# --------------------------------------------------------------------------------------------------------------------
def current_to_torque(current, unit: drivetrain_lib.ActuationUnit) -> np.ndarray:
    """Output-shaft torque T = K_T i_m n [N m] (eq. 1) of motor current i_m [A]."""
    return np.asarray(current, dtype=float) * unit.torque_constant * unit.ratio


def torque_to_current(torque, unit: drivetrain_lib.ActuationUnit) -> np.ndarray:
    """Motor current i_m = T / (K_T n) [A] that produces output torque T [N m] (inverse of eq. 1)."""
    return np.asarray(torque, dtype=float) / (unit.torque_constant * unit.ratio)
