"""Does a published interval hold on another machine? The evaluation protocol checked against itself.

A CPU with other last-bit rounding (glibc's FMA variants of sin / cos / exp, numpy's SIMD dispatch) runs the same
seed down another chaotic branch. We cannot pick the machine, but we can draw branches: the replicates of a seed
start from initial states perturbed by N(0, (1e-6)^2) m / rad, far below any physical effect and far above rounding.
For each policy this script runs the published protocol twice on disjoint perturbation streams ("machine A":
replicates 0..K-1, "machine B": replicates K..2K-1) and the old protocol (10 exact seeds), and reports whether each
protocol's mean lies inside the other run's interval.

    python benchmarks/protocol_check.py --output benchmarks/results/protocol_check.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from laelaps_dmc import evaluate

#: (task, policy spec) of every published policy.
POLICIES = [("trot_energy", "nominal"), ("trot_energy", "constant:agents/tuned_gait/gait.json"),
            ("trot", "agents/trot/policy.pt"), ("trot_energy", "agents/trot_energy/policy.pt"),
            ("trot_mech_energy", "agents/trot_mech_energy/policy.pt"),
            ("trot_joint_accel", "agents/trot_joint_accel/policy.pt")]


def cot(summary, ci):
    return {"mean": summary["cost_of_transport"]["mean"], **ci["cost_of_transport"]}


def inside(stats, interval) -> bool:
    return stats["mean"] is not None and interval["low"] <= stats["mean"] <= interval["high"]


def check(task: str, spec: str, num_workers: int) -> dict:
    p = evaluate.PUBLISHED
    k = p["replicates"]
    both = evaluate.evaluate(task, spec, p["episodes"], p["seed"], replicates=2 * k, perturbation=p["perturbation"],
                             num_workers=num_workers, progress=True)["episodes"]
    machine_a = [e for e in both if e["replicate"] < k]
    machine_b = [e for e in both if e["replicate"] >= k]
    old = evaluate.evaluate(task, spec, 10, p["seed"], num_workers=num_workers, progress=True)
    a, b = (cot(*evaluate.summarise(m)) for m in (machine_a, machine_b))
    old_cot = cot(old["summary"], old["ci95"])
    return {"task": task, "policy": spec, "published_a": a, "published_b": b, "old_10_exact": old_cot,
            "a_inside_b": inside(a, b), "b_inside_a": inside(b, a),
            "old_inside_a": inside(old_cot, a), "a_inside_old": inside(a, old_cot),
            "a_b_overlap": a["low"] <= b["high"] and b["low"] <= a["high"],
            "success_a": evaluate.summarise(machine_a)[0]["success"]["mean"],
            "success_b": evaluate.summarise(machine_b)[0]["success"]["mean"]}


def fmt(c):
    return f"{c['mean']:.3f} [{c['low']:.3f}, {c['high']:.3f}]" if c["mean"] is not None else "n/a"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", default=None, help="write the rows as JSON here")
    ap.add_argument("--num_workers", type=int, default=2)
    ap.add_argument("--resume", action="store_true", help="keep the rows already in --output, run the rest")
    args = ap.parse_args(argv)
    rows = []
    if args.resume and args.output and os.path.exists(args.output):
        with open(args.output) as fh:
            rows = json.load(fh)
    done = {(r["task"], r["policy"]) for r in rows}
    for task, spec in POLICIES:
        if (task, spec) in done:
            continue
        rows.append(check(task, spec, args.num_workers))
        if args.output:  # a row at a time: a killed run keeps what it measured
            os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
            tmp = args.output + ".tmp"
            with open(tmp, "w") as fh:
                json.dump(rows, fh, indent=1, allow_nan=False)
            os.replace(tmp, args.output)
    print("| policy | task | published, machine A | published, machine B | A in B / B in A | A, B overlap | "
          "old 10 exact | old in A / A in old |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['policy']} | {r['task']} | {fmt(r['published_a'])} | {fmt(r['published_b'])} | "
              f"{r['a_inside_b']} / {r['b_inside_a']} | {r.get('a_b_overlap')} | {fmt(r['old_10_exact'])} | "
              f"{r['old_inside_a']} / {r['a_inside_old']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
