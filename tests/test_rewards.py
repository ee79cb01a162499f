"""The reward registry: each variant on hand-made step records (no MuJoCo)."""

import dataclasses

import pytest

from laelaps_dmc.env import rewards
from laelaps_dmc.env.rewards import RewardWeights, StepRecord

W = RewardWeights()  # the paper's weights: w_x 35, w_y 15, w_en 3e-4; w_acc 2.5e-7; eps 0.05
STEP = StepRecord(e_act=40.0, e_el=20.0, joint_accel_integral=2.0e6, dx=0.1, abs_y_prev=0.02, abs_y_now=0.03,
                  dx_ep=0.45, weight=400.0)


def test_energy_total_is_equation_9():
    reward, ch = rewards.energy_total(STEP, W)
    assert ch["x"] == pytest.approx(35 * 0.1)
    assert ch["y"] == pytest.approx(-15 * (0.03 - 0.02))
    assert ch["energy"] == pytest.approx(-3e-4 * 60.0 / (0.45 + 0.05))
    assert reward == pytest.approx(3.5 - 0.15 - 0.036)


def test_energy_mechanical_uses_e_act_only():
    reward, ch = rewards.energy_mechanical(STEP, W)
    assert ch["energy"] == pytest.approx(-3e-4 * 40.0 / 0.5)
    assert reward == pytest.approx(ch["x"] + ch["y"] + ch["energy"])


def test_progress_has_no_energy_term():
    reward, ch = rewards.progress(STEP, W)
    assert set(ch) == {"x", "y"} and reward == pytest.approx(3.5 - 0.15)


def test_joint_accel_penalty():
    reward, ch = rewards.joint_accel(STEP, W)
    assert ch["joint_accel"] == pytest.approx(-2.5e-7 * 2.0e6)
    assert reward == pytest.approx(3.5 - 0.15 - 0.5)


def test_backward_progress_earns_abs_dx_and_energy_uses_clamped_distance():
    """Eq. (8) rewards |dx| (kept as published); eq. (7) divides by max(dx_ep, 0) + eps."""
    back = dataclasses.replace(STEP, dx=-0.1, dx_ep=-0.2)
    _, ch = rewards.energy_total(back, W)
    assert ch["x"] == pytest.approx(3.5)
    assert ch["energy"] == pytest.approx(-3e-4 * 60.0 / 0.05)


def test_a_failed_step_earns_no_progress():
    thrown_off = dataclasses.replace(STEP, dx=-8.0, failed=True)  # e.g. a belt carrying the robot off a treadmill
    for name in rewards.REWARDS:
        _, ch = rewards.get(name)(thrown_off, W)
        assert ch["x"] == 0.0, name


def test_a_fall_cost_is_paid_once_on_the_failing_step_by_every_variant():
    priced = RewardWeights(w_fall=50.0)
    for name in rewards.REWARDS:
        fn = rewards.get(name)
        plain, plain_ch = fn(dataclasses.replace(STEP, failed=True), W)
        fallen, fallen_ch = fn(dataclasses.replace(STEP, failed=True), priced)
        walking, walking_ch = fn(STEP, priced)
        assert "fall" not in plain_ch, name  # w_fall 0: the paper's rewards, channels unchanged
        assert fallen_ch["fall"] == -50.0 and fallen == pytest.approx(plain - 50.0), name
        assert walking_ch["fall"] == 0.0 and walking == pytest.approx(fn(STEP, W)[0]), name
        assert set(rewards.channels(name, priced)) == set(rewards.channels(name)) | {"fall"}, name


# (weight, the step record's field it prices, its value, the channel): each cost's weight times its record's measure.
PER_STEP_COSTS = [
    ("w_torque_limit", 10.0, "torque_excess_integral", 0.05, "torque_limit"),  # N m s beyond 0.9 of the limits
    ("w_action_rate", 2.0, "action_change_sq", 0.25, "action_rate"),  # e.g. one component moved half its box
    ("w_limit_hit", 2.0, "limit_ticks", 1, "limit_hit"),  # a step with one 2 ms tick at a limit
]


@pytest.mark.parametrize("weight,w,field,value,channel", PER_STEP_COSTS)
def test_a_per_step_cost_prices_its_measure_in_every_variant(weight, w, field, value, channel):
    priced = RewardWeights(**{weight: w})
    measured = dataclasses.replace(STEP, **{field: value})
    for name in rewards.REWARDS:
        fn = rewards.get(name)
        reward, ch = fn(measured, priced)
        assert ch[channel] == pytest.approx(-w * value), name
        assert reward == pytest.approx(fn(measured, W)[0] - w * value), name
        assert channel not in fn(measured, W)[1], name  # no weight: the paper's reward
        assert fn(STEP, priced)[1][channel] == 0.0, name  # nothing measured (no excess, no change): no cost


def test_the_speed_cap_rewards_progress_up_to_the_capped_speed_only_in_every_variant():
    """0.1 m in a 0.5 s step is 0.2 m/s: a 0.3 m/s cap leaves it, a 0.1 m/s cap pays 0.05 m of it; the other
    channels do not change."""
    step = dataclasses.replace(STEP, duration=0.5)
    for name in rewards.REWARDS:
        fn = rewards.get(name)
        plain, plain_ch = fn(step, W)
        assert fn(step, RewardWeights(speed_cap=0.3)) == (plain, plain_ch), name
        capped, capped_ch = fn(step, RewardWeights(speed_cap=0.1))
        assert capped_ch["x"] == pytest.approx(35 * 0.1 * 0.5), name
        assert {k: v for k, v in capped_ch.items() if k != "x"} == {k: v for k, v in plain_ch.items() if k != "x"}
        assert capped == pytest.approx(plain - 35 * (0.1 - 0.05)), name
        backward = dataclasses.replace(step, dx=-0.1)  # |dx| as eq. (8) rewards it, capped the same
        assert fn(backward, RewardWeights(speed_cap=0.1))[1]["x"] == pytest.approx(35 * 0.05), name
    with pytest.raises(ValueError, match=r"speed_cap=0\.3 m/s needs the agent step's duration > 0 s"):
        rewards.energy_total(STEP, RewardWeights(speed_cap=0.3))  # a record without the step's duration


def test_registry_names_and_channels():
    assert set(rewards.REWARDS) == {"energy_total", "energy_mechanical", "progress", "joint_accel", "energy_cot"}
    assert rewards.channels("energy_total") == ("x", "y", "energy")
    assert rewards.channels("joint_accel") == ("x", "y", "joint_accel")
    with pytest.raises(ValueError, match="unknown reward 'none'; valid rewards: .*energy_total"):
        rewards.get("none")


@pytest.mark.parametrize("field,value", [("w_en", -1.0), ("w_x", float("nan")), ("eps", 0.0), ("w_fall", -5.0),
                                         ("w_action_rate", -1.0), ("speed_cap", -0.3), ("speed_cap", float("inf")),
                                         ("soft_torque_limit", 0.0), ("soft_torque_limit", 1.5)])
def test_bad_weights_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        RewardWeights(**{field: value})


def test_energy_cot_prices_a_joule_the_same_at_every_step_and_needs_the_weight():
    early, late = dataclasses.replace(STEP, dx_ep=0.0), dataclasses.replace(STEP, dx_ep=3.9)
    assert rewards.energy_cot(early, W)[1]["energy"] == rewards.energy_cot(late, W)[1]["energy"] == \
        pytest.approx(-17.5 * 60.0 / 400.0)
    # eq. (7) prices the first step's joule (dx_ep + eps) / eps = 79 times the last one's
    ratio = rewards.energy_total(early, W)[1]["energy"] / rewards.energy_total(late, W)[1]["energy"]
    assert ratio == pytest.approx((3.9 + 0.05) / 0.05)
    with pytest.raises(ValueError, match="weight"):
        rewards.energy_cot(dataclasses.replace(STEP, weight=0.0), W)  # no m g in the record
    assert rewards.energy_cot(StepRecord(), W)[1]["energy"] == 0.0  # no energy, no weight needed
