"""Drivetrain friction identification (paper section 2.2, eqs. 1-2): constant-velocity samples -> f1, f2 -> model.

The paper ran each actuation unit at constant velocities (0-48 V at the motor terminals), measured the motor current
and the joint velocity, converted the current to output torque with

    T = K_T i_m n                                   (1)

and fitted the friction model

    tau_i = f1 qdot_i + f2 sign(qdot_i)             (2)

by linear least squares on both directions of motion (Fig. 2). This module does the same from a CSV file, writes the
identified drivetrain as JSON that `Laelaps(drivetrain=...)` / `suite.load(..., task_kwargs={"drivetrain": ...})`
accept, and runs the same experiment on the MuJoCo model (`simulate_experiment`) so that the chain
CSV -> fit -> model can be checked against the model's own f1, f2.

    python -m laelaps_dmc.identify_friction hip.csv --joint hip --plot hip.png --output params.json
    python -m laelaps_dmc.identify_friction knee.csv --joint knee --output params.json   # adds the knee
    python -m laelaps_dmc.identify_friction --simulate --joint knee --output_csv knee_sim.csv --plot knee.png
    then: suite.load("laelaps", "trot_energy", task_kwargs={"drivetrain": "params.json"})
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

from absl import flags

from laelaps_dmc import cli
from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc.env.robot import LEGS
# The library is laelaps_dmc.friction, one module per concept; its names are re-exported for `identify_friction.X`
# callers from before the split.
from laelaps_dmc.friction.experiment import (DEFAULT_SIM_VELOCITIES, INITIAL_HOLD, PASS_HOLD,  # noqa: F401
                                             SimulatedExperiment, Trapezoid, sample_pass, simulate_experiment)
from laelaps_dmc.friction.fit import (DEFAULT_VELOCITY_BAND, MIN_SAMPLES_PER_DIRECTION, FrictionFit,  # noqa: F401
                                      fit_friction, friction_model, identify, r_squared)
from laelaps_dmc.friction.measurements import (CSV_HELP, CURRENT_COLUMN, REQUIRED_COLUMNS,  # noqa: F401
                                               VELOCITY_COLUMN, VOLTAGE_COLUMN, FrictionDataError, Samples,
                                               current_to_torque, read_csv, torque_to_current, write_csv)
from laelaps_dmc.friction.params import identified_drivetrain, write_params  # noqa: F401
from laelaps_dmc.friction.plots import plot_fit  # noqa: F401
from laelaps_dmc.friction.stand import (HOLD_ARM_FOR_HIP, HOLD_HIP_FOR_KNEE, LIMIT_MARGIN, LINK_INERTIA,  # noqa: F401
                                        SIM_TIMESTEP, TestStand, hung_robot)

# `--help` prints the module docstring: the CSV format belongs there.
__doc__ += "\n" + CSV_HELP


# --------------------------------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------------------------------
def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module; a fresh FlagValues in tests)."""
    flags.DEFINE_enum("joint", None, drivetrain_lib.JOINT_TYPES, "(required) actuation unit: hip, or knee (the unit "
                      "driving the knee transmission arm)", flag_values=fv)
    flags.DEFINE_string("plot", None, "PNG: draw the samples and the fitted line (paper Fig. 2)", flag_values=fv)
    flags.DEFINE_string("output", None, "JSON: write the drivetrain with the identified f1 (damping), f2 "
                        "(frictionloss) of --joint; an existing file is the base, so hip and knee runs into one "
                        "file accumulate", flag_values=fv)
    flags.DEFINE_float("velocity_band", DEFAULT_VELOCITY_BAND, "exclude samples with |joint_velocity| <= this "
                       "[rad/s] from the fit", flag_values=fv)
    flags.DEFINE_string("drivetrain", None, "drivetrain JSON for K_T and n (and the simulated model); default: "
                        "the package defaults", flag_values=fv)
    flags.DEFINE_bool("abs_current", False, "the current column holds magnitudes; take the torque sign from the "
                      "velocity", flag_values=fv)
    flags.DEFINE_bool("simulate", False, "drive the joint of the MuJoCo model (hung in the air, other joints held) "
                      "at constant velocities and fit the recorded torque, instead of reading a CSV", flag_values=fv)
    flags.DEFINE_string("output_csv", None, "with --simulate: write the simulated samples in the CSV format",
                        flag_values=fv)
    flags.DEFINE_enum("leg", "RF", LEGS, "with --simulate: the leg whose joint is driven", flag_values=fv)
    flags.DEFINE_list("velocities", [f"{v:g}" for v in DEFAULT_SIM_VELOCITIES], "with --simulate: constant "
                      "speeds [rad/s], comma-separated, each run both ways", flag_values=fv)
    flags.DEFINE_bool("gravity", False, "with --simulate: keep gravity on", flag_values=fv)
    flags.DEFINE_bool("bias_correction", True, "with --simulate: subtract the model's known non-friction loads "
                      "(Coriolis, gravity, knee-loop constraint) from the actuator torque; --nobias_correction "
                      "records the raw actuator torque", flag_values=fv)


def _velocities(values: Sequence[str]) -> list:
    """--velocities as positive finite speeds [rad/s]."""
    try:
        out = [float(v) for v in values]
    except ValueError:
        out = []
    if not out or not all(math.isfinite(v) and v > 0 for v in out):
        raise cli.FlagError(f"--velocities={','.join(values)!r}: expected positive speeds [rad/s] separated by "
                            f"commas, e.g. 0.5,1.5,3")
    return out


def _drivetrain(path: Optional[str]) -> drivetrain_lib.Drivetrain:
    """--drivetrain loaded, its errors as one FlagError naming the file and the expected content."""
    try:
        return drivetrain_lib.load_drivetrain(path)
    except (ValueError, TypeError) as e:
        raise cli.FlagError(f"--drivetrain={path!r}: {e}; expected a JSON object {{\"hip\": {{field: value}}, "
                            f"\"knee\": {{...}}}} of drivetrain fields, as --output writes") from None


def _simulate(f, base: drivetrain_lib.Drivetrain, unit: drivetrain_lib.ActuationUnit):
    """--simulate: the experiment on the model, reported and (with --output_csv) written; returns it."""
    exp = simulate_experiment(f.joint, base, leg=f.leg, velocities=_velocities(f.velocities), gravity=f.gravity,
                              bias_correction=f.bias_correction)
    print(f"simulated {exp.info['sim_time']:.1f} s on {exp.info['joint_name']} (travel "
          f"{exp.info['travel'][0]:+.2f} .. {exp.info['travel'][1]:+.2f} rad, gravity "
          f"{'on' if f.gravity else 'off'}, bias correction {'on' if f.bias_correction else 'off'})")
    if f.output_csv:
        write_csv(f.output_csv, exp.samples, comments=[
            f"laelaps_dmc.identify_friction --simulate --joint {f.joint} --leg {f.leg}",
            f"model f1={exp.model_f1:g} N m s/rad, f2={exp.model_f2:g} N m; K_T={unit.torque_constant:g} "
            f"N m/A, n={unit.ratio:.6g}; voltage = R i + K_T n qdot with R={unit.winding_resistance:g} ohm",
            "joint_velocity [rad/s], motor_current [A], voltage [V]"])
        print(f"wrote {f.output_csv}")
    return exp


def run(f, data: Optional[str] = None) -> int:
    """The tool on parsed flag values `f` and the CSV path `data` (None with --simulate)."""
    if f.joint is None:
        raise cli.FlagError(f"--joint is required: one of {list(drivetrain_lib.JOINT_TYPES)}")
    cli.check(math.isfinite(f.velocity_band) and f.velocity_band >= 0, "velocity_band", f.velocity_band,
              "a finite speed >= 0 rad/s")
    if f.simulate and data:
        raise cli.FlagError(f"give either a DATA.csv ({data!r}) or --simulate, not both")
    if not f.simulate and not data:
        raise cli.FlagError("no DATA.csv given (or use --simulate); see --help for the CSV format")
    cli.check(f.simulate or not f.output_csv, "output_csv", f.output_csv, "only with --simulate")
    for name in ("plot", "output", "output_csv"):  # before the fit, so a bad path does not waste a simulation
        if f[name].value:
            cli.output_file(name, f[name].value)
    base = _drivetrain(f.drivetrain)
    unit = base.unit(f.joint)
    if f.simulate:
        exp = _simulate(f, base, unit)
        samples, source = exp.samples, f"simulated: {exp.info['joint_name']}, {len(exp.samples)} samples"
    else:
        samples, source = read_csv(data, abs_current=f.abs_current), data
    fit, torque = identify(samples, f.joint, base, velocity_band=f.velocity_band)
    print(f"{f.joint}: f1 = {fit.f1:.5g} N m s/rad (+-{fit.f1_stderr:.2g}), "
          f"f2 = {fit.f2:.5g} N m (+-{fit.f2_stderr:.2g}), R^2 = {fit.r2:.6f}, RMSE = {fit.rmse:.3g} N m, "
          f"{fit.n_samples} samples ({fit.n_positive} +, {fit.n_negative} -; {fit.n_excluded} excluded within "
          f"|qdot| <= {fit.velocity_band:g} rad/s); K_T = {unit.torque_constant:g} N m/A, "
          f"n = gearbox x belt = {unit.ratio:.5g}")
    if f.simulate:
        e1 = (fit.f1 - exp.model_f1) / exp.model_f1 if exp.model_f1 else float("nan")
        e2 = (fit.f2 - exp.model_f2) / exp.model_f2 if exp.model_f2 else float("nan")
        print(f"model: f1 = {exp.model_f1:.5g}, f2 = {exp.model_f2:.5g}; fit error f1 {e1:+.3%}, f2 {e2:+.3%}")
    if f.plot:
        plot_fit(f.plot, samples.velocity, torque, fit, f.joint,
                 title=f"{f.joint} friction model (eq. 2){' - simulated' if f.simulate else ''}")
        print(f"wrote {f.plot}")
    if f.output:
        write_params(f.output, fit, f.joint, base=base, source=source)
        print(f"wrote {f.output} (load with drivetrain={f.output!r})")
    return 0


if __name__ == "__main__":
    cli.run_tool(define_flags, run, positional=1)

