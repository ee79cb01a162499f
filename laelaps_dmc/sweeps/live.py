"""What a trial reports to Tune's live table: its progress while it trains (read from the tail of its metrics.csv
every `trial.REPORT_SECONDS`; rows the writer has not finished are skipped) and, once evaluated, its final metrics."""

from __future__ import annotations

import csv
import io
import os
from typing import Any, Dict, List

from laelaps_dmc.sweeps import results, state


def _complete_rows(text: str) -> List[Dict[str, str]]:
    """Rows of a CSV text whose last line may be cut short (the writer is running): complete rows only."""
    text = text[: text.rfind("\n") + 1]
    return [r for r in csv.DictReader(io.StringIO(text)) if None not in r.values()]


def progress(spec: Dict[str, Any], tail_bytes: int = 65536) -> Dict[str, Any]:
    """The trial's progress for the live table, from the tail of its metrics.csv: step, episodes, the last training
    episode's return / distance [m] / CoT and the last evaluation's distance [m]."""
    path = os.path.join(spec["logdir"], "metrics.csv")
    out: Dict[str, Any] = {"phase": "train", "step": 0}
    try:
        with open(path, "rb") as f:
            header = f.readline()
            start = max(len(header), os.fstat(f.fileno()).st_size - tail_bytes)
            f.seek(start)
            tail = f.read()
    except OSError:
        return out
    if start > len(header):
        tail = tail[tail.find(b"\n") + 1:]  # the tail starts inside a row
    rows = _complete_rows((header + tail).decode(errors="replace"))
    for row in rows:
        if row.get("step"):
            out["step"] = int(float(row["step"]))
        if row.get("episodes"):
            out["episodes"] = int(float(row["episodes"]))
        if row.get("kind") == "episode":  # the last episode's values; an undefined CoT is left out
            for key, label in (("return", "ep_return"), ("distance", "ep_distance"), ("cost_of_transport", "ep_cot")):
                out.pop(label, None)
                if row.get(key):
                    out[label] = float(row[key])
        if row.get("kind") == "eval" and row.get("distance"):
            out["eval_distance"] = float(row["distance"])
        if row.get("train_seconds"):
            out["train_seconds"] = float(row["train_seconds"])
    if out["step"] >= spec["total_steps"]:
        out["phase"] = "evaluate"
    return _rounded(out)


def final_metrics(spec: Dict[str, Any]) -> Dict[str, Any]:
    """The live table's last row of a finished trial: the final evaluation's means (undefined values left out)."""
    data = state.read_evaluation(spec["logdir"]) or {}
    row = results.result_row(data) if data else {}
    out = {"phase": "done", "step": data.get("steps"), "train_seconds": data.get("train_seconds"),
           "cot": row.get("cost_of_transport"), "cot_low": row.get("cost_of_transport_low"),
           "cot_high": row.get("cost_of_transport_high"), "success": row.get("success"), "speed": row.get("speed")}
    return _rounded({k: v for k, v in out.items() if v is not None})


def _rounded(metrics: Dict[str, Any]) -> Dict[str, Any]:
    """Readable table cells: seconds to 1 s, the rest to 4 significant digits."""
    return {k: (round(v) if k == "train_seconds" else float(f"{v:.4g}")) if isinstance(v, float) else v
            for k, v in metrics.items()}
