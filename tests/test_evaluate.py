"""The evaluation tool: per-episode numbers consistent with the task's metrics, the report files, bad input."""

import json

import numpy as np
import pytest

from laelaps_dmc import evaluate


def test_evaluate_nominal_summary_is_consistent():
    result = evaluate.evaluate("trot_energy", "nominal", episodes=2, task_kwargs={"time_limit": 2.0})
    assert len(result["episodes"]) == 2
    for ep in result["episodes"]:
        assert ep["steps"] == 4 and not ep["fallen"]
        assert ep["cost_of_transport"] == pytest.approx(ep["energy_total"] / (40.0 * 9.81 * ep["distance"]),
                                                        rel=1e-6)
        assert ep["energy_total"] == pytest.approx(ep["energy_mechanical"] + ep["energy_electrical"])
        assert ep["trace"]["trunk_xy"][-1][0] == pytest.approx(ep["distance"], abs=1e-6)
    assert result["summary"]["distance"] == pytest.approx(np.mean([e["distance"] for e in result["episodes"]]))


def test_cli_writes_report(tmp_path, capsys):
    rc = evaluate.main(["--policy", "nominal,random", "--episodes", "1", "--task", "trot",
                        "--output_dir", str(tmp_path)])
    assert rc == 0
    assert (tmp_path / "evaluation.png").stat().st_size > 10_000
    report = json.loads((tmp_path / "report.json").read_text())
    assert [r["policy"] for r in report] == ["nominal", "random"]
    assert "| nominal |" in (tmp_path / "report.md").read_text()


def test_cli_bad_input(tmp_path, capsys):
    assert evaluate.main(["--task", "gallop"]) == 2
    assert "unknown task 'gallop'" in capsys.readouterr().err
    assert evaluate.main(["--policy", str(tmp_path / "missing.pt"), "--episodes", "1"]) == 2
    assert "missing.pt" in capsys.readouterr().err
    with pytest.raises(ValueError, match="episodes=0"):
        evaluate.evaluate("trot", "nominal", episodes=0)
