"""What the motors do under a policy: gains recorded as commanded, torques within their limits, a stiffer loop
tracking the toes more closely, and the report's command refusing bad input by name."""

import json

import numpy as np
import pytest
from absl import flags

from laelaps_dmc import actuation, cli
from laelaps_dmc.control.controller import NOMINAL_LEG_ACTION

#: Two seconds: the standing start's first gait cycle and one more.
SHORT = {"time_limit": 2.0, "goal_distance": 100.0}


def _gait_with_gains(tmp_path, gains, name):
    path = tmp_path / name
    path.write_text(json.dumps({"action": list(np.tile(NOMINAL_LEG_ACTION, 4)) + [float(g) for g in gains]}))
    return "constant:" + str(path)


def test_the_gains_recorded_are_the_commanded_ones_and_the_torques_stay_within_their_limits(tmp_path):
    gains = (1500.0, 35.0, 2500.0, 80.0)
    summary, arrays, limit = actuation.run_episode("trot_energy_gains", _gait_with_gains(tmp_path, gains, "g.json"),
                                                   seed=0, task_kwargs=SHORT)
    assert arrays["tau"].shape == (1000, 8) and arrays["toe_error"].shape == (1000, 4)  # 2 s of 2 ms ticks
    np.testing.assert_allclose(np.diff(arrays["t"]), 0.002, atol=1e-12)
    np.testing.assert_allclose(limit, np.tile([70.21, 109.76], 4))  # paper section 2.2
    # The first step starts with the task's gains (config.kp, kv), then the action's act from its first tick.
    assert summary["kp_hip_max"] == summary["kp_hip_min"] == gains[0]
    assert summary["kv_knee_max"] == summary["kv_knee_min"] == gains[3]
    assert np.all(np.abs(arrays["tau"]) <= limit + 1e-9)
    assert 0 < summary["peak_torque_fraction_knee"] <= 1 and 0 < summary["peak_torque_fraction_hip"] <= 1
    assert summary["toe_error_rms"] < summary["toe_error_p95"] < summary["toe_error_max"]
    assert summary["min_joint_limit_margin"] > 0 and summary["joint_limit_ticks"] == 0
    json.dumps(summary, allow_nan=False)


def test_a_stiffer_loop_tracks_the_toes_more_closely(tmp_path):
    soft = actuation.run_episode("trot_energy_gains", _gait_with_gains(tmp_path, (800, 25, 800, 60), "soft.json"),
                                 seed=0, task_kwargs=SHORT)[0]
    stiff = actuation.run_episode("trot_energy_gains", _gait_with_gains(tmp_path, (4000, 60, 4000, 90), "stiff.json"),
                                  seed=0, task_kwargs=SHORT)[0]
    assert stiff["toe_error_rms"] < 0.85 * soft["toe_error_rms"], (soft["toe_error_rms"], stiff["toe_error_rms"])


def test_the_steady_window_leaves_out_the_start_and_is_undefined_when_the_episode_ends_inside_it():
    t = np.arange(1, 11) * 0.2  # 10 ticks over 2 s, 5 of them after 1 s
    tau = np.zeros((10, 8))
    tau[0, 0] = 70.21  # a hip at its limit in the first tick only
    arrays = {"t": t, "tau": tau, "toe_error": np.full((10, 4), 0.002), "kp": np.full((10, 8), 2000.0),
              "kv": np.full((10, 8), 40.0), "limit_margin": np.full((10, 8), 0.5),
              "liftoff": np.zeros((10, 4), bool), "steady": t > 1.0 + 1e-9}
    limit = np.tile([70.21, 109.76], 4)
    s = actuation.episode_summary(arrays, limit, {"cost_of_transport": float("nan"), "success": True})
    assert s["peak_torque_fraction_hip"] == 1.0 and s["saturated_share_hip"] == pytest.approx(0.1)
    assert s["peak_torque_fraction_hip_steady"] == 0.0 and s["saturated_share_hip_steady"] == 0.0
    assert s["toe_error_rms"] == pytest.approx(2.0) and s["cost_of_transport"] is None  # mm; NaN never reported
    early = {k: v[:4] for k, v in arrays.items()}
    s = actuation.episode_summary(early, limit, {"success": False, "fallen": True})
    assert s["peak_torque_fraction_hip_steady"] is None and s["toe_error_max_steady"] is None
    table = actuation.markdown_table(actuation.summarise([s], resamples=100), limit)
    assert "n/a" in table and "nan" not in table.lower()


def _flags(*args):
    fv = flags.FlagValues()
    actuation.define_flags(fv)
    fv(["actuation", *args])
    return fv


@pytest.mark.parametrize("args, match", [(["--episodes", "0"], "--episodes=0"),
                                         (["--task", "gallop"], "--task='gallop'"),
                                         (["--policy", "missing.pt"], "missing.pt")])
def test_bad_input_is_a_one_line_error_naming_the_value(args, match):
    with pytest.raises(cli.FlagError, match=match):
        actuation.run(_flags(*args))


def test_the_report_writes_its_table_json_and_plot(tmp_path):
    out = tmp_path / "report"
    assert actuation.run(_flags("--task", "trot_energy", "--episodes", "2", "--task_kwargs", json.dumps(SHORT),
                                "--output_dir", str(out))) == 0
    report = json.loads((out / "actuation.json").read_text())
    assert [e["seed"] for e in report["episodes"]] == [100, 101]
    assert report["summary"]["kp_hip_max"]["mean"] == 2000.0  # trot_energy: the fixed default gains
    assert "python -m laelaps_dmc.actuation" in (out / "actuation.md").read_text()
    assert (out / "actuation.png").stat().st_size > 10_000


def test_a_learned_policy_file_runs_through_the_observer():
    """A policy.pt reads the observation (a constant ignores it): the shipped trot_energy agent on its task."""
    import os
    shipped = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "agents", "trot_energy",
                           "policy.pt")
    summary, arrays, _ = actuation.run_episode("trot_energy", shipped, seed=0, task_kwargs=SHORT)
    assert arrays["tau"].shape[0] == 1000 and summary["kp_hip_max"] == 2000.0


def test_under_action_blend_the_recorded_gains_are_the_ramped_ones():
    from laelaps_dmc import suite
    env = suite.load("laelaps", "trot_energy_gains", task_kwargs={"random": 0, "action_blend": 0.1, **SHORT})
    env.reset()
    observer = actuation.ActuationObserver(env)
    env.add_tick_callback(observer)
    first = env.task.nominal_action
    second = first.copy()
    second[12:] = [1000.0, 70.0, 800.0, 70.0]
    env.step(first)
    env.step(second)
    kp_hip = observer.arrays()["kp"][:, 0]
    assert np.all(kp_hip[:251] == 2000.0)  # the first step, and the second's first tick (the blend's start)
    assert np.all(np.diff(kp_hip[250:301]) < 0) and np.all(kp_hip[300:] == 1000.0)  # 50 ticks = 0.1 s


def test_the_constant_gait_plus_gains_hits_the_hip_limit_only_at_liftoff():
    """Eq. (5)'s stance ends at -V_st and eq. (4)'s swing starts at rest: the velocity set-point's step at liftoff
    (t_traj = 0) is where the PV law clips, one tick per leg per gait cycle, and nowhere else (BUILD_NOTES)."""
    import os
    gait = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "agents", "tuned_gait_gains",
                        "gait.json")
    summary, arrays, _ = actuation.run_episode("trot_energy_gains", "constant:" + gait, seed=100,
                                               task_kwargs={"time_limit": 3.0, "goal_distance": 100.0})
    assert summary["saturated_share_hip_steady"] > 0
    assert summary["saturated_share_hip_steady_off_liftoff"] == 0.0
    assert arrays["liftoff"].sum(axis=0).tolist() == [3, 3, 3, 3]  # 3 s, one liftoff per leg per 1 s cycle



def test_the_task_counts_the_ticks_at_a_torque_limit_that_the_observer_sees():
    """`torque_limit_share`, the episode metric --keep_best_no_torque_limit reads, is the share of the ticks after the
    first gait cycle at which the observer's recorded torques sit at a limit; 0 for a gait that never clips."""
    import os
    root = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "agents", "tuned_gait_gains")
    shares = {}
    for name in ("gait.json", "no_clip_gait_local.json"):
        summary, arrays, limit = actuation.run_episode("trot_energy_gains", "constant:" + os.path.join(root, name),
                                                       seed=100, task_kwargs={"time_limit": 3.0, "goal_distance": 100.0})
        at_limit = (np.abs(arrays["tau"]) >= limit - 1e-9).any(axis=1)
        steady = arrays["steady"]
        assert arrays["t"][steady].min() == pytest.approx(1.0 + 0.002)  # after the first gait cycle, T_step = 1 s
        assert summary["torque_limit_share"] == pytest.approx(at_limit[steady].mean(), abs=1e-12)
        shares[name] = summary["torque_limit_share"]
    assert shares["gait.json"] > 0 and shares["no_clip_gait_local.json"] == 0.0
