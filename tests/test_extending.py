"""docs/extending.md's worked example runs as written: a new reward variant is one function and one entry."""

import os
import re

from laelaps_dmc.env import rewards

DOC = os.path.join(os.path.dirname(__file__), os.pardir, "docs", "extending.md")


def test_the_worked_reward_example_runs(capsys):
    text = open(DOC).read()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    try:
        exec(compile(block, "docs/extending.md", "exec"), {"__name__": "extending_example"})
        out = capsys.readouterr().out
        assert "reward_energy" in out and "reward_x" in out
        assert "energy_electrical" in rewards.REWARDS
    finally:
        rewards.REWARDS.pop("energy_electrical", None)  # leave the registry as the package defines it
