"""The package's layers and their import directions (docs/architecture.md, "Layers"), read from the source.

    leaf      statistics, versions                         nothing of ours
    control   laelaps_dmc/control/                          leaf; no dm_control, MuJoCo or torch
    env       laelaps_dmc/env/                              control, leaf; no torch, TorchRL or JAX
    learning  laelaps_dmc/learning/                         env, control, leaf; no JAX
    mjx       laelaps_dmc/mjx/                              learning, env, control, leaf
    commands  every other module (train, evaluate, ...)     anything below, and each other without a cycle

`laelaps_dmc/__init__.py`, `suite.py` and `config.py` are the public face (re-exports) and may import any layer.
Every import counts, also one inside a function: a lazy import is still a dependency.
"""

import ast
import os

import pytest

PACKAGE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "laelaps_dmc")
LEAF = {"statistics", "versions", "_moved"}
PUBLIC = {"__init__", "suite", "config"}
ALLOWED = {
    "leaf": set(),
    "control": {"leaf"},
    "env": {"control", "leaf"},
    "learning": {"env", "control", "leaf"},
    "mjx": {"learning", "env", "control", "leaf"},
    "commands": {"mjx", "learning", "env", "control", "leaf", "commands", "public"},
    "public": {"mjx", "learning", "env", "control", "leaf", "commands", "public"},
}
#: Third-party packages a layer must not import.
FORBIDDEN = {
    "control": {"dm_control", "mujoco", "torch", "torchrl", "tensordict", "jax"},
    "env": {"torch", "torchrl", "tensordict", "jax"},
    "learning": {"jax"},
}


def modules():
    """{dotted name: path} of every module of the package."""
    out = {}
    for folder, _, files in os.walk(PACKAGE):
        for f in files:
            if f.endswith(".py"):
                rel = os.path.relpath(os.path.join(folder, f), os.path.dirname(PACKAGE))[:-3]
                name = rel.replace(os.sep, ".")
                out[name[:-len(".__init__")] if name.endswith(".__init__") else name] = os.path.join(folder, f)
    return out


def layer(name: str) -> str:
    parts = name.split(".")[1:]
    if not parts:
        return "public"
    if len(parts) > 1 or parts[0] in ("control", "env", "learning", "mjx"):
        return parts[0] if parts[0] in ALLOWED else "commands"
    if parts[0] in LEAF:
        return "leaf"
    return "public" if parts[0] in PUBLIC else "commands"


def imports(path: str, known) -> tuple:
    """(our modules, third-party top-level packages) that the file imports anywhere."""
    ours, third = set(), set()
    for node in ast.walk(ast.parse(open(path).read())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] == "laelaps_dmc":
                for alias in node.names:  # `from laelaps_dmc.env import tasks` imports the module env.tasks
                    sub = f"{node.module}.{alias.name}"
                    ours.add(sub if sub in known else node.module)
            else:
                third.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            for alias in node.names:
                top = alias.name.split(".")[0]
                (ours.add(alias.name) if top == "laelaps_dmc" else third.add(top))
    return ours, third


def graph():
    known = modules()
    return {name: imports(path, known) for name, path in known.items()}, known


def test_every_module_imports_only_the_layers_below_it():
    edges, _ = graph()
    wrong = []
    for name, (ours, third) in edges.items():
        src = layer(name)
        for dep in ours:
            dst = layer(dep)
            if dst != src and dst not in ALLOWED[src] or (src == dst == "leaf" and dep != name):
                wrong.append(f"{name} ({src}) imports {dep} ({dst})")
        for pkg in third & FORBIDDEN.get(src, set()):
            wrong.append(f"{name} ({src}) imports {pkg}")
    assert not wrong, "\n".join(sorted(wrong))


def test_no_import_cycle():
    edges, known = graph()
    deps = {n: {d for d in ours if d in known and d != n and layer(d) != "public"} for n, (ours, _) in edges.items()
            if layer(n) != "public"}
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = "open"
        stack.append(n)
        for d in sorted(deps.get(n, ())):
            if state.get(d) == "open":
                cycles.append(" -> ".join(stack[stack.index(d):] + [d]))
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = "done"

    for n in sorted(deps):
        if n not in state:
            visit(n)
    assert not cycles, "\n".join(cycles)


def test_the_rule_sees_a_wrong_import(tmp_path):
    """The checker itself: an env module that imports the learning side is reported."""
    bad = tmp_path / "bad.py"
    bad.write_text("import torch\nfrom laelaps_dmc.learning import policy\n")
    ours, third = imports(str(bad), modules())
    assert "laelaps_dmc.learning.policy" in ours and "torch" in third
    assert layer("laelaps_dmc.env.tasks") == "env" and "learning" not in ALLOWED["env"]
    assert "torch" in FORBIDDEN["env"]


@pytest.mark.parametrize("old, new", [("tasks", "laelaps_dmc.env.tasks"), ("policy", "laelaps_dmc.learning.policy"),
                                      ("controller", "laelaps_dmc.control.controller")])
def test_the_flat_module_paths_still_import_with_a_warning_naming_the_new_one(old, new):
    import importlib
    import sys

    sys.modules.pop(f"laelaps_dmc.{old}", None)
    with pytest.warns(DeprecationWarning, match=f"moved to {new}"):
        module = importlib.import_module(f"laelaps_dmc.{old}")
    assert module is importlib.import_module(new)
    from laelaps_dmc import load_policy  # the function users call stays where it was
    assert callable(load_policy)
