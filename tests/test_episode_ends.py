"""benchmarks/episode_ends.py: a treadmill episode's end is named by where the trunk left the deck."""

import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import episode_ends  # noqa: E402
from laelaps_dmc import suite  # noqa: E402


def record(x, y, fallen, success=False):
    return {"fallen": fallen, "success": success, "trace": {"trunk_xy": [[0.0, 0.0], [x, y]]}}


@pytest.fixture(scope="module")
def deck():
    arena = suite.load("laelaps", "treadmill_trot_energy", task_kwargs={"random": 0}).task.arena
    assert arena.deck_size == (3.0, 1.0)
    return arena


@pytest.mark.parametrize("x, y, fallen, success, end", [
    (0.3, 0.0, False, True, "goal"),
    (0.3, 0.0, False, False, "time out"),
    (0.3, 0.1, True, False, "fall"),              # on the deck: the trunk fell
    (1.52, 0.0, True, False, "off the front"),    # faster than the belt
    (-1.6, 0.1, True, False, "off the back"),     # slower than the belt
    (0.4, -0.55, True, False, "off the side"),    # turned
    (1.55, 0.0, True, True, "goal, then off the front"),
])
def test_the_end_is_where_the_trunk_left_the_deck(deck, x, y, fallen, success, end):
    assert episode_ends.end_of(record(x, y, fallen, success), deck) == end


def test_a_bad_condition_is_refused_by_name(capsys):
    with pytest.raises(SystemExit, match=r"--condition='treadmill'.*allowed: flat"):
        episode_ends.main(["--policy", "nominal", "--condition", "treadmill", "--output_dir", "unused"])
