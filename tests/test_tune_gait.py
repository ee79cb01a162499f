"""tune_gait: the search space, the failure penalty, a tiny deterministic and resumable search, refused flags."""

import json
import subprocess
import sys

import numpy as np
import pytest
from absl import flags

from laelaps_dmc import cli, tune_gait
from laelaps_dmc.control.controller import ACTION_LOWER_PER_LEG, ACTION_UPPER_PER_LEG
from laelaps_dmc.learning.action_prior import TUNED_GAINS_FILE

#: 2 agent steps per episode: the tiny searches below cost a few seconds.
SHORT = '{"time_limit": 1.0}'


def _flags(*args):
    fv = flags.FlagValues()
    tune_gait.define_flags(fv)
    fv(["tune_gait", "--noprogress", *args])
    return fv


def test_spaces_share_parameters_between_the_right_legs():
    # RF, RH, LF, LH: the diagonal space gives RF and LH one triple, RH and LF the other.
    action = tune_gait.expand([0.01, -0.50, 0.05, -0.02, -0.55, 0.07], "diagonal").reshape(4, 3)
    np.testing.assert_array_equal(action[0], action[3])
    np.testing.assert_array_equal(action[1], action[2])
    assert action[0].tolist() == [0.01, -0.50, 0.05]
    same = tune_gait.expand([0.0, -0.5, 0.06], "same").reshape(4, 3)
    assert (same == same[0]).all()
    assert tune_gait.expand(np.arange(12.0), "leg").tolist() == list(np.arange(12.0))


def test_unit_coordinates_map_onto_the_action_bounds():
    z = np.array([0.0, 1.0, 0.5])
    np.testing.assert_allclose(tune_gait.from_unit(z, "same"),
                               [ACTION_LOWER_PER_LEG[0], ACTION_UPPER_PER_LEG[1], np.mean([0.0, 0.10])])
    x = np.array([-0.04, -0.52, 0.06])
    np.testing.assert_allclose(tune_gait.from_unit(tune_gait.to_unit(x, "same"), "same"), x)
    np.testing.assert_allclose(tune_gait.from_unit([-1.0, 2.0, 0.5], "same")[:2],
                               [ACTION_LOWER_PER_LEG[0], ACTION_UPPER_PER_LEG[1]])  # clipped


def test_a_gains_search_spans_the_tasks_gain_box():
    """With the task argument gain_upper the unit cube's far corner is the narrower box's, not the controller's."""
    from laelaps_dmc.control.controller import GAIN_LOWER, GAIN_UPPER
    cap = [5000.0, 45.0, 5000.0, 180.0]
    top = tune_gait.from_unit(np.ones(7), "same", gains=True, gain_upper=cap)
    np.testing.assert_allclose(top[3:], cap)
    np.testing.assert_allclose(tune_gait.from_unit(np.ones(7), "same", gains=True)[3:], GAIN_UPPER)
    x = np.concatenate([[-0.04, -0.52, 0.06], [2000.0, 40.0, 600.0, 78.0]])
    np.testing.assert_allclose(tune_gait.from_unit(tune_gait.to_unit(x, "same", True, cap), "same", True, cap), x)
    assert tune_gait.from_unit(np.zeros(7), "same", True, cap)[3:].tolist() == GAIN_LOWER.tolist()


def test_failures_cost_more_than_any_success_and_less_the_further_they_got():
    ok = {"success": True, "cost_of_transport": 1.3, "distance": 4.1}
    assert tune_gait.episode_cost(ok, goal=4.0, failure_cost=5.0) == 1.3
    near = {"success": False, "cost_of_transport": 0.9, "distance": 3.0}
    far = {"success": False, "cost_of_transport": 0.9, "distance": 0.5}
    back = {"success": False, "cost_of_transport": None, "distance": -0.2}
    costs = [tune_gait.episode_cost(e, 4.0, 5.0) for e in (near, far, back)]
    assert 5.0 < costs[0] < costs[1] < costs[2] == 10.0


def test_with_no_torque_limit_a_clipping_trot_is_a_failure_counted_as_actuation_counts_it():
    from laelaps_dmc import actuation
    gait = json.load(open(TUNED_GAINS_FILE))["action"]
    soft = list(gait)
    soft[13] = 45.0  # the hip Kv below which this gait's liftoff step no longer clips (BUILD_NOTES)
    kwargs = {"time_limit": 3.0}
    clipped = tune_gait.run_episode("trot_energy_gains", gait, 100, kwargs, count_limit_ticks=True)
    clean = tune_gait.run_episode("trot_energy_gains", soft, 100, kwargs, count_limit_ticks=True)
    summary, arrays, _ = actuation.run_episode("trot_energy_gains", "constant:" + TUNED_GAINS_FILE, 100,
                                               kwargs)
    steady = int(arrays["steady"].sum())
    assert clipped["steady_torque_limit_ticks"] == round(summary["saturated_share_hip_steady"] * steady) > 0
    assert clean["steady_torque_limit_ticks"] == 0
    assert "steady_torque_limit_ticks" not in tune_gait.run_episode("trot_energy_gains", gait, 100, kwargs)
    ok = {"success": True, "cost_of_transport": 0.7, "distance": 4.1}
    assert tune_gait.episode_cost({**ok, "steady_torque_limit_ticks": 0}, 4.0, 5.0) == 0.7
    assert tune_gait.episode_cost({**ok, "steady_torque_limit_ticks": 2}, 4.0, 5.0) == 5.0


def test_tiny_search_is_deterministic_writes_strict_json_and_resumes(tmp_path, capsys):
    args = ["--task_kwargs", SHORT, "--episodes", "2", "--popsize", "3", "--generations", "2", "--seed", "3"]
    out_a, out_b = tmp_path / "a" / "gait.json", tmp_path / "b" / "gait.json"
    assert tune_gait.run(_flags(*args, "--output", str(out_a))) == 0
    printed = capsys.readouterr().out
    assert "best action" in printed and "rank" in printed
    assert tune_gait.run(_flags(*args, "--output", str(out_b))) == 0
    gait_a = json.loads(out_a.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    gait_b = json.loads(out_b.read_text())
    assert gait_a["action"] == gait_b["action"] and gait_a["cost"] == gait_b["cost"]
    assert len(gait_a["action"]) == 12 and gait_a["task"] == "trot_energy"
    assert [e["seed"] for e in gait_a["episodes"]] == [0, 1]
    assert gait_a["search"]["evaluations"] == 6 and gait_a["search"]["episodes_simulated"] == 12
    assert len(gait_a["search"]["runners_up"]) == 5
    assert gait_a["cost"] <= min(r["cost"] for r in gait_a["search"]["runners_up"])

    # Rerun: every candidate comes from the log, nothing is simulated again, the result is the same.
    log = out_a.with_name("gait_evaluations.jsonl")
    lines = log.read_text().splitlines()
    assert len(lines) == 1 + 6
    assert tune_gait.run(_flags(*args, "--output", str(out_a))) == 0
    assert log.read_text().splitlines() == lines
    assert json.loads(out_a.read_text())["action"] == gait_a["action"]
    # A kill mid-write leaves a cut line: it is dropped and that candidate simulated again.
    log.write_text("\n".join(lines[:-1]) + "\n" + lines[-1][:20])
    assert tune_gait.run(_flags(*args, "--output", str(out_a))) == 0
    assert len(log.read_text().splitlines()) == 1 + 6
    # The log of one search does not resume another.
    with pytest.raises(ValueError, match="failure_cost"):
        tune_gait.run(_flags(*args, "--failure_cost", "9", "--output", str(out_a)))


@pytest.mark.parametrize("flag, value", [("episodes", "0"), ("popsize", "1"), ("generations", "0"),
                                         ("sigma0", "0"), ("failure_cost", "-1"), ("num_workers", "0"),
                                         ("start", "0.5,-0.52,0.06"), ("start", "1,2"), ("task", "gallop"),
                                         ("output", "gait.txt")])
def test_impossible_flags_are_refused_naming_the_flag(flag, value, tmp_path):
    extra = [] if flag == "output" else ["--output", str(tmp_path / "g.json")]
    with pytest.raises(cli.FlagError, match=f"--{flag}="):
        tune_gait.run(_flags(f"--{flag}={value}", *extra))
    assert not (tmp_path / "g_evaluations.jsonl").exists()


def test_command_line_error_is_one_line_with_status_2():
    proc = subprocess.run([sys.executable, "-m", "laelaps_dmc.tune_gait", "--episodes", "0"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "python -m laelaps_dmc.tune_gait: error: --episodes=0 is not allowed; expected an integer >= 1"]


def test_two_worker_processes_give_the_serial_search(tmp_path):
    args = ["--task_kwargs", SHORT, "--episodes", "2", "--popsize", "2", "--generations", "1"]
    tune_gait.run(_flags(*args, "--output", str(tmp_path / "serial.json")))
    tune_gait.run(_flags(*args, "--num_workers", "2", "--output", str(tmp_path / "parallel.json")))
    serial, parallel = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("serial", "parallel"))
    assert parallel["action"] == serial["action"] and parallel["episodes"] == serial["episodes"]


def test_a_gains_search_tunes_seven_numbers_within_the_gain_box_and_resumes(tmp_path, capsys):
    from laelaps_dmc.control.controller import GAIN_LOWER, GAIN_UPPER
    out = str(tmp_path / "gains.json")
    args = ["--task", "trot_energy_gains", "--task_kwargs", SHORT, "--episodes", "1", "--popsize", "3",
            "--generations", "2", "--output", out]
    assert tune_gait.run(_flags(*args)) == 0
    gait = json.load(open(out))
    action = np.asarray(gait["action"])
    assert action.shape == (16,)
    assert np.all((action[12:] >= GAIN_LOWER) & (action[12:] <= GAIN_UPPER))
    assert (action[:12].reshape(4, 3) == action[:3]).all()  # --space same: one (x0, y0, a) for every leg
    assert gait["search"]["start_gains"] == [2000.0, 40.0, 2000.0, 60.0]  # the task's default gains
    log = str(tmp_path / "gains_evaluations.jsonl")
    n = len(open(log).readlines())
    capsys.readouterr()
    assert tune_gait.run(_flags(*args)) == 0  # the same search again: replayed from the log, nothing simulated
    assert len(open(log).readlines()) == n and "resuming" in capsys.readouterr().err
    # The 12-number tasks have no gains to start from.
    with pytest.raises(cli.FlagError, match="start_gains"):
        tune_gait.run(_flags("--start_gains", "2000,40,2000,60", "--output", str(tmp_path / "g.json")))


def test_a_phase_gains_search_tunes_a_stance_and_a_swing_set_of_gains(tmp_path):
    from laelaps_dmc.control.controller import GAIN_LOWER, GAIN_UPPER
    out = str(tmp_path / "phase.json")
    kwargs = '{"time_limit": 1.0, "phase_gains": true}'
    args = ["--task", "trot_energy_gains", "--task_kwargs", kwargs, "--episodes", "1", "--popsize", "3",
            "--generations", "1", "--start_gains", "2144,67.9,603,75.9", "--output", out]
    assert tune_gait.run(_flags(*args)) == 0
    gait = json.load(open(out))
    action = np.asarray(gait["action"])
    assert action.shape == (20,)
    assert np.all((action[12:].reshape(2, 4) >= GAIN_LOWER) & (action[12:].reshape(2, 4) <= GAIN_UPPER))
    assert gait["search"]["start_gains"] == [2144.0, 67.9, 603.0, 75.9] * 2  # four numbers start both phases
    assert not np.array_equal(action[12:16], action[16:])  # the two sets are searched apart
    # Eight numbers (stance, then swing) only where the action has both sets.
    assert tune_gait.run(_flags(*args[:-4], "--start_gains", "2144,67.9,603,75.9,2144,45,603,75.9",
                                "--output", str(tmp_path / "eight.json"))) == 0
    assert json.load(open(tmp_path / "eight.json"))["search"]["start_gains"][4:] == [2144.0, 45.0, 603.0, 75.9]
    with pytest.raises(cli.FlagError, match="start_gains.*four numbers"):
        tune_gait.run(_flags("--task", "trot_energy_gains", "--start_gains", "2144,67.9,603,75.9,2144,45,603,75.9",
                             "--output", str(tmp_path / "g.json")))
