"""The metric schema: one meaning per name, the episode record, the documented table."""

import math
import os

import pytest

from laelaps_dmc.env import metrics


def test_every_name_has_one_entry_with_a_unit_and_a_meaning():
    names = [m.name for m in metrics.EPISODE_METRICS + metrics.STEP_METRICS + metrics.RECORD_METRICS]
    assert len(names) == len(set(names))
    assert all(metrics.describe(n).unit and metrics.describe(n).meaning for n in names)
    assert metrics.describe("reward_energy").unit == "1"
    with pytest.raises(KeyError, match="unknown metric 'episode_distance'"):
        metrics.describe("episode_distance")


def test_episode_record_types_and_undefined_cot():
    task_metrics = {m.name: 1.0 for m in metrics.EPISODE_METRICS}
    task_metrics.update(distance=-0.2, cost_of_transport=metrics.COT_UNDEFINED, success=0.0)
    record = metrics.episode_record(task_metrics, episode_return=3.5, steps=7)
    assert tuple(record) == metrics.EPISODE_KEYS
    assert record["cost_of_transport"] is None and record["success"] is False and record["steps"] == 7
    task_metrics["energy_total"] = math.nan
    with pytest.raises(ValueError, match="energy_total=nan is not finite"):
        metrics.episode_record(task_metrics, 0.0, 1)


def test_docs_table_is_current():
    doc = open(os.path.join(os.path.dirname(__file__), os.pardir, "docs", "metrics.md")).read()
    assert metrics.markdown_table() in doc
