"""Would the newest physics stack change our results? The check a maintainer runs before a release.

    python benchmarks/dependency_drift.py                                   # the newest mujoco / dm-control / mjx
    python benchmarks/dependency_drift.py --pin mujoco==4.1.0 --pin dm-control==1.0.53

1. Builds a throw-away virtual environment (`--workdir`, default ~/dependency_drift; never inside the repository)
   with pyproject.toml's dependencies and its `dev` extra, where the exactly pinned physics packages (mujoco,
   dm-control, mujoco-mjx, jax, jaxlib) are unpinned, so pip takes the newest the registry offers, or the versions
   given with `--pin`; the CPU torch build as in requirements.lock; the project itself without dependencies.
2. Runs there the behaviour reference (tests/test_behaviour_reference.py: the four paper tasks against their
   recording) and the fast tests (`FAST_TESTS`: model, control, energy, rewards, tasks, packaging, export, ...).
3. Re-evaluates the nominal gait, the tuned gait and every shipped agent with the published protocol
   (`laelaps_dmc.evaluate.PUBLISHED`) and compares each with its published evaluation: the CoT and success, old and
   new, and whether the new mean lies inside the published 95 % interval.
4. Prints the table (markdown) and writes `drift.json` and `drift.md` into the work directory.

Decision rule (BUILD_NOTES, "Dependencies and the lock file"): move the pins only if every test passes and every
policy's new CoT interval overlaps its published one with the success rate inside its published interval; then
re-record the behaviour reference and the lock in the commit that moves them.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The packages pinned exactly because they are (or run) the physics.
PHYSICS = ("mujoco", "dm-control", "mujoco-mjx", "jax", "jaxlib")
#: The CPU torch build these machines carry (as in requirements.in); torch does not change the physics.
TORCH = "torch==2.13.0"
FAST_TESTS = ["tests/test_robot.py", "tests/test_scene.py", "tests/test_controller.py", "tests/test_energy.py",
              "tests/test_planner_kinematics.py", "tests/test_rewards.py", "tests/test_metrics.py",
              "tests/test_tasks.py", "tests/test_new_tasks.py", "tests/test_packaging.py", "tests/test_gait.py",
              "tests/test_export.py", "tests/test_gymnasium.py", "tests/test_torchrl_env.py",
              "tests/test_shipped_agent.py", "tests/test_mjx.py"]
REFERENCE_TEST = "tests/test_behaviour_reference.py"
#: (name, task, policy spec, published report, label inside it): every published evaluation.
PUBLISHED = [
    ("nominal", "trot_energy", "nominal", "agents/tuned_gait/report.json", "nominal"),
    ("tuned_gait", "trot_energy", "constant:agents/tuned_gait/gait.json", "agents/tuned_gait/report.json",
     "constant:tuned_gait/gait"),
] + [(a, a, f"agents/{a}/policy.pt", f"agents/{a}/evaluation.json", None)
     for a in ("trot", "trot_energy", "trot_mech_energy", "trot_joint_accel")]


def _name(requirement: str) -> str:
    return re.split(r"[\s\[<>=!~;]", requirement.strip(), maxsplit=1)[0].lower().replace("_", "-")


def requirements(pins: dict) -> list:
    """pyproject's dependencies and `dev` extra, the physics unpinned (or at `pins`), plus the CPU torch."""
    with open(os.path.join(REPO, "pyproject.toml"), "rb") as fh:
        project = tomllib.load(fh)["project"]
    out = []
    for req in project["dependencies"] + project["optional-dependencies"]["dev"]:
        name = _name(req)
        if name in PHYSICS:
            extras = re.search(r"\[[^\]]*\]", req)
            req = pins.get(name, name + (extras.group(0) if extras else ""))
        out.append(req)
    return out + [TORCH]


def run(cmd, log, timeout=None, **kw) -> subprocess.CompletedProcess:
    print("+", " ".join(cmd), flush=True)
    with open(log, "a") as fh:
        fh.write("+ " + " ".join(cmd) + "\n")
        fh.flush()
        return subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, timeout=timeout, **kw)


def pytest_summary(log_text: str) -> str:
    """The last line pytest printed ("12 passed, 1 failed in 3.2s"), or what went wrong."""
    lines = [line for line in log_text.splitlines() if re.search(r"\b(passed|failed|error|no tests ran)\b", line)]
    return lines[-1].strip("= ") if lines else "no pytest summary (see the log)"


def run_tests(python, files, log, env) -> dict:
    start = os.path.getsize(log) if os.path.exists(log) else 0
    try:
        proc = run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", *files], log, timeout=3600, cwd=REPO,
                   env=env)
        code = proc.returncode
    except subprocess.TimeoutExpired:
        code = "timeout"
    with open(log) as fh:
        fh.seek(start)
        text = fh.read()
    return {"passed": code == 0, "exit": code, "summary": pytest_summary(text)}


def published_cot(report: str, label) -> dict:
    with open(os.path.join(REPO, report)) as fh:
        entries = json.load(fh)
    entry = entries[0] if label is None else next(e for e in entries if e["label"] == label)
    return {"mean": entry["summary"]["cost_of_transport"]["mean"], **entry["ci95"]["cost_of_transport"],
            "success": entry["summary"]["success"]["mean"], "success_low": entry["ci95"]["success"]["low"],
            "success_high": entry["ci95"]["success"]["high"], "episodes": len(entry["episodes"]),
            "replicates": entry.get("replicates", 1)}


def evaluate_in(python, name, task, spec, out_dir, log, env, num_workers) -> dict:
    target = os.path.join(out_dir, name)
    cmd = [python, "-m", "laelaps_dmc.evaluate", f"--task={task}", f"--policy={spec}", f"--output_dir={target}",
           f"--num_workers={num_workers}", "--noprogress"]
    proc = run(cmd, log, timeout=7200, cwd=REPO, env=env)
    if proc.returncode != 0:
        return {"mean": None, "low": None, "high": None, "success": None, "error": f"exit {proc.returncode}"}
    with open(os.path.join(target, "report.json")) as fh:
        entry = json.load(fh)[0]
    return {"mean": entry["summary"]["cost_of_transport"]["mean"], **entry["ci95"]["cost_of_transport"],
            "success": entry["summary"]["success"]["mean"], "episodes": len(entry["episodes"])}


def _f(x, digits=3):
    return "n/a" if x is None else f"{x:.{digits}f}"


def table(result: dict) -> str:
    v = result["versions"]
    lines = [f"Drift check of {time.strftime('%Y-%m-%d', time.gmtime(result['time']))}: "
             + ", ".join(f"{k} {v.get(k, '?')}" for k in ("mujoco", "dm-control", "mujoco-mjx", "jax")),
             "", "| check | result |", "|---|---|"]
    for name, t in result["tests"].items():
        lines.append(f"| {name} | {'pass' if t['passed'] else 'FAIL'}: {t['summary']} |")
    lines += ["", "| policy | task | CoT published [95 %] | CoT new [95 %] | new mean inside? | intervals agree? | "
              "success old -> new |", "|---|---|---|---|---|---|---|"]
    for row in result["policies"]:
        old, new = row["published"], row["new"]
        lines.append(f"| {row['name']} | {row['task']} | {_f(old['mean'])} [{_f(old['low'])}, {_f(old['high'])}] | "
                     f"{_f(new['mean'])} [{_f(new['low'])}, {_f(new['high'])}] | "
                     f"{'yes' if row['inside'] else 'no'} | {'yes' if row['consistent'] else 'NO'} | "
                     f"{_f(old['success'], 2)} -> {_f(new['success'], 2)} |")
    lines += ["", f"Verdict: {'every test passes and every result holds' if result['holds'] else 'does NOT hold'}."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--workdir", default=os.path.expanduser("~/dependency_drift"),
                    help="the throw-away venv, logs and evaluations go here (outside the repository)")
    ap.add_argument("--pin", action="append", default=[], metavar="NAME==VERSION",
                    help=f"a version for one of {', '.join(PHYSICS)} (default: the newest)")
    ap.add_argument("--num_workers", type=int, default=2, help="evaluation processes")
    ap.add_argument("--reuse_venv", action="store_true", help="keep an existing venv in --workdir")
    args = ap.parse_args(argv)
    pins = {}
    for pin in args.pin:
        if "==" not in pin or _name(pin) not in PHYSICS:
            ap.error(f"--pin {pin!r}: expected NAME==VERSION with NAME one of {', '.join(PHYSICS)}")
        pins[_name(pin)] = pin
    workdir = os.path.abspath(args.workdir)
    if os.path.commonpath([workdir, REPO]) == REPO:
        ap.error(f"--workdir {workdir!r} lies inside the repository; choose a folder outside it")
    os.makedirs(workdir, exist_ok=True)
    venv, log = os.path.join(workdir, "venv"), os.path.join(workdir, "drift.log")
    python = os.path.join(venv, "bin", "python")
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    env.pop("PYTHONPATH", None)
    if not (args.reuse_venv and os.path.exists(python)):
        run([sys.executable, "-m", "venv", "--clear", venv], log, check=True)
        run([python, "-m", "pip", "install", "-q", "--upgrade", "pip"], log, check=True)
        run([python, "-m", "pip", "install", "-q", *requirements(pins)], log, check=True)
        run([python, "-m", "pip", "install", "-q", "--no-deps", "-e", REPO], log, check=True)
    probe = ("import json, importlib.metadata as m; print(json.dumps({n: m.version(n) for n in "
             f"{list(PHYSICS) + ['torch', 'torchrl', 'numpy']!r}}}))")
    versions = json.loads(subprocess.run([python, "-c", probe], capture_output=True, text=True, check=True).stdout)
    print("versions:", versions, flush=True)
    result = {"time": time.time(), "versions": versions, "pins": pins, "tests": {}, "policies": []}
    result["tests"]["behaviour reference"] = run_tests(python, [REFERENCE_TEST], log, env)
    result["tests"]["fast tests"] = run_tests(python, FAST_TESTS, log, env)
    for name, task, spec, report, label in PUBLISHED:
        old = published_cot(report, label)
        new = evaluate_in(python, name, task, spec, os.path.join(workdir, "evaluations"), log, env, args.num_workers)
        inside = new["mean"] is not None and old["low"] <= new["mean"] <= old["high"]
        # Two estimates of one distribution agree when their intervals overlap: a mean inside the other's 95 %
        # interval is a stricter test that heavy-tailed CoTs fail by chance (BUILD_NOTES, "Numbers that reproduce
        # on another machine": two runs of this protocol on one stack did so once in six policies).
        consistent = (new["mean"] is not None and new["low"] <= old["high"] and old["low"] <= new["high"]
                      and old["success_low"] <= new["success"] <= old["success_high"])
        result["policies"].append({"name": name, "task": task, "policy": spec, "published": old, "new": new,
                                   "inside": inside, "consistent": consistent})
        print(f"{name}: published {_f(old['mean'])} [{_f(old['low'])}, {_f(old['high'])}], new {_f(new['mean'])}",
              flush=True)
    result["holds"] = all(t["passed"] for t in result["tests"].values()) and all(
        r["consistent"] for r in result["policies"])
    with open(os.path.join(workdir, "drift.json"), "w") as fh:
        json.dump(result, fh, indent=1, allow_nan=False)
    text = table(result)
    with open(os.path.join(workdir, "drift.md"), "w") as fh:
        fh.write(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
