"""drivetrain friction identification (paper section 2.2, eqs. 1-2)."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from absl import flags

from laelaps_dmc import cli
from laelaps_dmc.control import drivetrain as drivetrain_lib
from laelaps_dmc import identify_friction as idf
from laelaps_dmc import suite


# --- helpers -----------------------------------------------------------------------------------------------------------
def _cli(*args):
    """The command in this process: flags parsed into a fresh FlagValues, the CSV path positional, then `run`."""
    fv = flags.FlagValues()
    idf.define_flags(fv)
    data = cli.no_positional_args(fv(["identify_friction", *args]), allowed=1)
    return idf.run(fv, *data)


def _tool(*args):
    """`python -m laelaps_dmc.identify_friction ARGS` in a subprocess."""
    return subprocess.run([sys.executable, "-m", "laelaps_dmc.identify_friction", *args], capture_output=True,
                          text=True, timeout=120, cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _synthetic(f1, f2, noise, joint="hip", speeds=(0.3, 0.8, 1.5, 2.5, 4.0), reps=8, seed=0):
    """Samples (velocity [rad/s], current [A]) of tau = f1 qdot + f2 sign(qdot) + N(0, noise) through eq. (1)."""
    rng = np.random.default_rng(seed)
    v = np.repeat(np.concatenate([speeds, -np.asarray(speeds)]), reps) * (1 + 0.01 * rng.standard_normal(
        2 * len(speeds) * reps))
    tau = f1 * v + f2 * np.sign(v) + noise * rng.standard_normal(v.size)
    unit = drivetrain_lib.Drivetrain().unit(joint)
    return v, tau, tau / (unit.torque_constant * unit.ratio)


def _write(tmp_path, text, name="data.csv"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _csv_text(v, i, header="joint_velocity,motor_current"):
    return header + "\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(v, i))


# --- eq. (1) -----------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("joint", ["hip", "knee"])
def test_current_torque_conversion_is_eq1(joint):
    unit = drivetrain_lib.Drivetrain().unit(joint)
    n = unit.gearbox_ratio * unit.belt_ratio
    assert idf.current_to_torque(2.0, unit) == pytest.approx(unit.torque_constant * 2.0 * n)
    np.testing.assert_allclose(idf.torque_to_current(idf.current_to_torque([-1.5, 0.3], unit), unit), [-1.5, 0.3])


# --- eq. (2): synthetic data ------------------------------------------------------------------------------------------
def _independent_fit(v, tau):
    """Closed-form 2x2 normal equations and R^2 by its definition, without numpy's lstsq."""
    s = np.sign(v)
    a11, a12, a22 = np.sum(v * v), np.sum(v * s), np.sum(s * s)
    b1, b2 = np.sum(v * tau), np.sum(s * tau)
    det = a11 * a22 - a12 * a12
    f1 = (b1 * a22 - a12 * b2) / det
    f2 = (a11 * b2 - a12 * b1) / det
    pred = [f1 * x + f2 * (1 if x > 0 else -1) for x in v]
    mean = sum(tau) / len(tau)
    ss_res = sum((t - p) ** 2 for t, p in zip(tau, pred))
    ss_tot = sum((t - mean) ** 2 for t in tau)
    return f1, f2, 1 - ss_res / ss_tot


@pytest.mark.parametrize("f1,f2,noise", [(0.1, 0.6, 0.02), (0.35, 1.4, 0.05), (0.02, 2.0, 0.1)])
def test_fit_recovers_synthetic_friction_and_r2(f1, f2, noise):
    v, tau, _ = _synthetic(f1, f2, noise)
    fit = idf.fit_friction(v, tau, velocity_band=0.05)
    ref_f1, ref_f2, ref_r2 = _independent_fit(v, tau)
    assert fit.f1 == pytest.approx(ref_f1, rel=1e-9)
    assert fit.f2 == pytest.approx(ref_f2, rel=1e-9)
    assert fit.r2 == pytest.approx(ref_r2, rel=1e-9)
    # Against the truth: within 4 standard errors, which the noise keeps small.
    assert abs(fit.f1 - f1) < 4 * fit.f1_stderr and fit.f1_stderr < 0.1 * noise
    assert abs(fit.f2 - f2) < 4 * fit.f2_stderr and fit.f2_stderr < 0.2 * noise
    assert fit.rmse == pytest.approx(noise, rel=0.25)
    assert 0.9 < fit.r2 <= 1.0
    assert (fit.n_samples, fit.n_positive, fit.n_negative, fit.n_excluded) == (80, 40, 40, 0)


def test_fit_is_exact_without_noise_and_r2_drops_with_noise():
    v, tau, _ = _synthetic(0.2, 0.9, 0.0)
    fit = idf.fit_friction(v, tau)
    assert (fit.f1, fit.f2) == pytest.approx((0.2, 0.9), rel=1e-12)
    assert fit.r2 == pytest.approx(1.0)
    noisy = idf.fit_friction(*_synthetic(0.2, 0.9, 0.3)[:2])
    assert noisy.r2 < 0.98


def test_velocity_band_excludes_near_zero_samples():
    v, tau, _ = _synthetic(0.1, 0.6, 0.0)
    v = np.concatenate([v, [0.0, 0.01, -0.02]])
    tau = np.concatenate([tau, [0.0, 0.3, -0.1]])  # stiction: below the Coulomb level
    fit = idf.fit_friction(v, tau, velocity_band=0.05)
    assert fit.n_excluded == 3 and (fit.f1, fit.f2) == pytest.approx((0.1, 0.6))
    assert idf.fit_friction(v, tau, velocity_band=0.0).n_excluded == 1  # only the exact zero


# --- CSV reading and validation ---------------------------------------------------------------------------------------
def test_read_csv_with_units_comments_extra_and_voltage_columns(tmp_path):
    text = ("# bench run 3\n\nTime [s], Joint_Velocity [rad/s], Motor_Current (A), Voltage [V]\n"
            "0.0, 1.0, 0.5, 12\n0.1, -2.0, -0.7, -24\n")
    s = idf.read_csv(_write(tmp_path, text))
    np.testing.assert_allclose(s.velocity, [1.0, -2.0])
    np.testing.assert_allclose(s.current, [0.5, -0.7])
    np.testing.assert_allclose(s.voltage, [12, -24])


def test_abs_current_takes_sign_from_velocity(tmp_path):
    s = idf.read_csv(_write(tmp_path, "joint_velocity,motor_current\n1,0.5\n-2,0.7\n"), abs_current=True)
    np.testing.assert_allclose(s.current, [0.5, -0.7])


@pytest.mark.parametrize("text,match", [
    ("joint_velocity,current\n1,2\n", r"missing required column\(s\) \['motor_current'\]"),
    ("velocity,motor_current\n1,2\n", r"missing required column\(s\) \['joint_velocity'\]"),
    ("joint_velocity,motor_current\n1,2\n2,abc\n", r"line 3, column 'motor_current': 'abc' is not a number"),
    ("joint_velocity,motor_current\n1,2\n,3\n", r"line 3, column 'joint_velocity': empty cell"),
    ("joint_velocity,motor_current\n1,nan\n", r"line 2, column 'motor_current': 'nan' is not a finite number"),
    ("joint_velocity,motor_current\n1,2,3\n", r"line 2: 3 field\(s\), the header has 2"),
    ("joint_velocity,motor_current\n", r"header but no data rows"),
    ("# only a comment\n", r"no header row"),
])
def test_malformed_csv_gives_clear_error(tmp_path, text, match):
    with pytest.raises(idf.FrictionDataError, match=match):
        idf.read_csv(_write(tmp_path, text))


def test_missing_file_error(tmp_path):
    with pytest.raises(idf.FrictionDataError, match="does not exist"):
        idf.read_csv(str(tmp_path / "nope.csv"))


def test_fewer_than_three_samples_per_direction(tmp_path):
    path = _write(tmp_path, _csv_text([0.5, 1.0, 2.0, 3.0, -1.0, -2.0, -0.01], [1, 1, 2, 2, -1, -2, 0]))
    samples = idf.read_csv(path)
    with pytest.raises(idf.FrictionDataError, match=r"only 2 sample\(s\) in the negative direction.*at least 3"):
        idf.identify(samples, "hip", velocity_band=0.05)
    with pytest.raises(idf.FrictionDataError, match=r"only 2 sample\(s\) in the negative direction"):
        _cli(path, "--joint", "hip")


def test_all_samples_at_one_velocity(tmp_path):
    v = [1.0] * 4 + [-1.0] * 4
    path = _write(tmp_path, _csv_text(v, [0.2] * 4 + [-0.2] * 4))
    with pytest.raises(idf.FrictionDataError, match=r"all samples are at one speed .* 1 rad/s.*cannot be separated"):
        idf.identify(idf.read_csv(path), "knee")


def test_negative_fit_is_not_written(tmp_path):
    v = np.array([1, 2, 3, -1, -2, -3.0])
    fit = idf.fit_friction(v, -0.5 * np.sign(v) + 0.1 * v)  # sign convention reversed
    with pytest.raises(idf.FrictionDataError, match=r"f2 \(Coulomb\) = -0.5 is negative"):
        idf.write_params(str(tmp_path / "p.json"), fit, "hip")


# --- CLI, JSON round trip into the model -------------------------------------------------------------------------------
def test_cli_fit_plot_json_round_trip(tmp_path, capsys):
    v, _, i = _synthetic(0.3, 1.2, 0.01, joint="hip")
    csv_path = _write(tmp_path, _csv_text(v, i), "hip.csv")
    v, _, i = _synthetic(0.25, 0.8, 0.01, joint="knee", seed=1)
    knee_path = _write(tmp_path, _csv_text(v, i), "knee.csv")
    params, plot = str(tmp_path / "params.json"), str(tmp_path / "figures" / "hip.png")  # figures/: created
    assert _cli(csv_path, "--joint", "hip", "--plot", plot, "--output", params) == 0
    out = capsys.readouterr().out
    printed = dict(re.findall(r"(f1|f2|R\^2) = ([-0-9.e+]+)", out))
    assert float(printed["f1"]) == pytest.approx(0.3, abs=0.01)
    assert float(printed["f2"]) == pytest.approx(1.2, abs=0.02)
    assert 0.999 < float(printed["R^2"]) <= 1 and " 80 samples (40 +, 40 -" in out
    assert (tmp_path / "figures" / "hip.png").stat().st_size > 10_000
    # A second run into the same file adds the knee and keeps the hip.
    assert _cli(knee_path, "--joint", "knee", "--output", params) == 0
    data = json.loads((tmp_path / "params.json").read_text())
    assert set(data["fit"]) == {"hip", "knee"}
    dt = drivetrain_lib.load_drivetrain(params)
    assert dt.hip.viscous_friction == pytest.approx(0.3, abs=0.01)
    assert dt.hip.coulomb_friction == pytest.approx(1.2, abs=0.02)
    assert dt.knee.viscous_friction == pytest.approx(0.25, abs=0.01)
    assert dt.knee.coulomb_friction == pytest.approx(0.8, abs=0.02)
    assert dt.hip.torque_constant == drivetrain_lib.DEFAULT_HIP.torque_constant

    # The suite takes the file as the drivetrain: the compiled model's damping / frictionloss change.
    default_env = suite.load("laelaps", "trot_energy")
    env = suite.load("laelaps", "trot_energy", task_kwargs={"drivetrain": params})
    default, model = default_env.physics.named.model, env.physics.named.model
    for leg in ("RF", "LH"):
        hip, arm = f"laelaps/{leg}_hip", f"laelaps/{leg}_knee_motor"
        assert model.dof_damping[hip][0] == pytest.approx(dt.hip.viscous_friction)
        assert model.dof_frictionloss[hip][0] == pytest.approx(dt.hip.coulomb_friction)
        assert model.dof_damping[arm][0] == pytest.approx(dt.knee.viscous_friction)
        assert model.dof_frictionloss[arm][0] == pytest.approx(dt.knee.coulomb_friction)
        assert default.dof_damping[hip][0] == pytest.approx(drivetrain_lib.DEFAULT_HIP.viscous_friction)
        assert default.dof_frictionloss[arm][0] == pytest.approx(drivetrain_lib.DEFAULT_KNEE.coulomb_friction)
        assert model.dof_frictionloss[hip][0] != pytest.approx(default.dof_frictionloss[hip][0])


# --- the simulated experiment -----------------------------------------------------------------------------------------
MODEL = {"hip": {"viscous_friction": 0.35, "coulomb_friction": 1.4},
         "knee": {"viscous_friction": 0.22, "coulomb_friction": 0.9}}


@pytest.mark.parametrize("joint", ["hip", "knee"])
def test_simulated_experiment_recovers_model_friction(joint, tmp_path):
    exp = idf.simulate_experiment(joint, drivetrain=MODEL, leg="LF", velocities=(0.5, 1.5, 3.0))
    assert exp.model_f1 == MODEL[joint]["viscous_friction"] and exp.model_f2 == MODEL[joint]["coulomb_friction"]
    # The frictionloss soft constraint saturates at f2 once the joint slides (0.2 ms step).
    np.testing.assert_allclose(np.abs(exp.friction_force), exp.model_f2, rtol=1e-3)
    assert np.all(exp.velocity_std < 1e-2)
    # Through the CSV format and back, as a real measurement would go.
    path = str(tmp_path / "sim.csv")
    idf.write_csv(path, exp.samples, comments=["simulated"])
    fit, _ = idf.identify(idf.read_csv(path), joint, MODEL)
    assert fit.f1 == pytest.approx(exp.model_f1, rel=0.05)
    assert fit.f2 == pytest.approx(exp.model_f2, rel=0.05)
    assert fit.r2 > 0.99 and fit.n_positive >= 9 and fit.n_negative >= 9


def test_simulate_cli_writes_csv_and_params(tmp_path, capsys):
    model, csv_path = str(tmp_path / "model.json"), str(tmp_path / "samples" / "knee.csv")  # samples/: created
    params = str(tmp_path / "fits" / "p.json")
    drivetrain_lib.load_drivetrain(MODEL).save_json(model)
    assert _cli("--simulate", "--joint", "knee", "--drivetrain", model, "--velocities", "1,3",
                "--output_csv", csv_path, "--output", params) == 0
    assert "fit error f1" in capsys.readouterr().out
    samples = idf.read_csv(csv_path)
    assert samples.voltage is not None and np.all(np.sign(samples.voltage) == np.sign(samples.velocity))
    dt = drivetrain_lib.load_drivetrain(params)
    assert dt.knee.viscous_friction == pytest.approx(0.22, rel=0.05)
    assert dt.knee.coulomb_friction == pytest.approx(0.9, rel=0.05)


# --- command-line errors ----------------------------------------------------------------------------------------------
def test_help_exits_0_and_shows_the_csv_format():
    proc = _tool("--help")
    assert proc.returncode == 0, proc.stderr
    assert "motor_current" in proc.stdout and "T = K_T i_m n" in proc.stdout
    assert "--velocities" in proc.stdout and "--[no]bias_correction" in proc.stdout


@pytest.mark.parametrize("content,match", [
    (None, r"--drivetrain='.*bad.json': drivetrain file .* does not exist; expected a JSON object"),
    ("{not json", r"--drivetrain='.*bad.json': drivetrain file .* is not valid JSON"),
    ('{"hip": {"torque_constant": -1}}', r"--drivetrain='.*bad.json': drivetrain parameter torque_constant=-1 "
                                         r"must be a finite number > 0"),
])
def test_bad_drivetrain_file_is_one_line_exit_2(tmp_path, content, match):
    bad = tmp_path / "bad.json"
    if content is not None:
        bad.write_text(content)
    csv_path = _write(tmp_path, _csv_text(*_synthetic(0.3, 1.2, 0.0)[::2]))
    proc = _tool(csv_path, "--joint", "hip", "--drivetrain", str(bad))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("python -m laelaps_dmc.identify_friction: error: ")
    assert re.search(match, lines[0]), lines[0]


def test_bad_csv_and_flag_values_are_one_line_exit_2(tmp_path):
    bad_csv = _write(tmp_path, "joint_velocity,motor_current\n1,abc\n")
    proc = _tool(bad_csv, "--joint", "hip")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == (f"python -m laelaps_dmc.identify_friction: error: {bad_csv} line 2, column "
                                   "'motor_current': 'abc' is not a number")
    proc = _tool(bad_csv, "--joint", "elbow")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "--joint" in proc.stderr and "hip" in proc.stderr and "knee" in proc.stderr


@pytest.mark.parametrize("args,match", [
    (["data.csv"], r"--joint is required: one of \['hip', 'knee'\]"),
    (["--joint", "hip"], r"no DATA.csv given"),
    (["data.csv", "--joint", "hip", "--simulate"], r"either a DATA.csv .* or --simulate"),
    (["a.csv", "b.csv", "--joint", "hip"], r"unexpected arguments: b.csv"),
    (["--simulate", "--joint", "hip", "--velocities", "1,x"], r"--velocities='1,x': expected positive speeds"),
    (["--simulate", "--joint", "hip", "--velocities", "-1"], r"--velocities='-1': expected positive speeds"),
    (["data.csv", "--joint", "hip", "--velocity_band", "-0.1"], r"--velocity_band=-0.1 is not allowed"),
    (["data.csv", "--joint", "hip", "--output_csv", "x.csv"], r"--output_csv='x.csv' is not allowed; expected only "
                                                               r"with --simulate"),
])
def test_bad_command_lines_are_refused_before_any_work(args, match):
    with pytest.raises(cli.FlagError, match=match):
        _cli(*args)


def test_nobias_correction_records_the_raw_actuator_torque(capsys):
    assert _cli("--simulate", "--joint", "hip", "--velocities", "1,3", "--nobias_correction", "--leg", "LH") == 0
    out = capsys.readouterr().out
    assert "bias correction off" in out and "LH_hip" in out and "fit error f1" in out
