r"""Exports a trained policy (`policy.pt`) to ONNX for the robot's computer: `python -m laelaps_dmc.export`.

    python -m laelaps_dmc.export agents/trot_energy/policy.pt --output policy.onnx
    python -m laelaps_dmc.export agents/trot_energy/policy.pt          # writes ./policy.onnx (the name is printed)

The ONNX graph is the deterministic policy of `laelaps_dmc.load_policy`, end to end:

    input  "observation"  float32 (batch, obs_dim)   the flat eq. (11) vector (`observations.flatten_observation`):
                                                     IMU linear velocity [m/s], angular velocity [rad/s] and
                                                     roll-pitch-yaw [rad], each a 10-frame history, oldest first
    output "action"       float32 (batch, 12)        (x0, y0, a) for RF, RH, LF, LH [m]: ellipse centre and radius
                          action = clip(prior + tanh(loc) * scale, low, high), loc = first 12 outputs of the MLP,
                          scale = high - prior where tanh(loc) >= 0 else prior - low, prior = the box's middle
                          unless the policy was trained with an action prior (under its symmetric map both
                          scales are the larger of the two; `action_prior.scales`)

The graph is written with `onnx.helper` from the weights in the policy file (Gemm + activation per layer, then
Slice, Tanh, Mul, Add, Max, Min), so no torch exporter (and no onnxscript) is involved and the graph is the same
whatever the torch version. Opset 17 and IR version 8 load in onnxruntime 1.12 and later, Python or C++.

After writing, the tool runs the file in onnxruntime on `--check_samples` random observations and compares it with
`load_policy` (maximum absolute difference must be <= `--tolerance` metres); without onnxruntime it says the check
was skipped.
"""

from __future__ import annotations

import json
import os
from typing import Optional

import numpy as np
from absl import flags

from laelaps_dmc import cli
from laelaps_dmc.learning import action_prior
from laelaps_dmc.learning.policy import Policy, interface, load_policy

INPUT_NAME, OUTPUT_NAME = "observation", "action"
#: Opset and IR version: old enough for the onnxruntime of a robot's Linux image (1.12 and later), new enough for Gemm
#: broadcasting and Slice with tensor inputs.
OPSET, IR_VERSION = 17, 8
#: Default check tolerance [m]: float32 arithmetic against load_policy's float64 tanh map (errors are ~1e-8 m).
TOLERANCE = 1e-5
_ONNX_ACTIVATIONS = {"ReLU": "Relu", "Tanh": "Tanh", "ELU": "Elu"}


def _import_onnx():
    try:
        import onnx
    except ImportError:
        raise RuntimeError("ONNX export needs the onnx package: pip install 'laelaps_dmc[onnx]' "
                           "(or pip install onnx onnxruntime)") from None
    return onnx


def _mlp_nodes(policy: Policy):
    """(Linear weight, bias, activation op or None) per layer of `policy.net`, input first."""
    import torch
    layers, modules = [], list(policy.net)
    for i, module in enumerate(modules):
        if isinstance(module, torch.nn.Linear):
            nxt = modules[i + 1] if i + 1 < len(modules) else None
            act = None
            if nxt is not None and not isinstance(nxt, torch.nn.Linear):
                name = type(nxt).__name__
                if name not in _ONNX_ACTIVATIONS:
                    raise ValueError(f"policy {policy.path}: activation {name} has no ONNX mapping; "
                                     f"supported: {sorted(_ONNX_ACTIVATIONS)}")
                if name == "ELU" and float(nxt.alpha) != 1.0:
                    raise ValueError(f"policy {policy.path}: ELU alpha {nxt.alpha} (only 1.0 is exported)")
                act = _ONNX_ACTIVATIONS[name]
            layers.append((module.weight.detach().cpu().numpy().astype(np.float32),
                           module.bias.detach().cpu().numpy().astype(np.float32), act))
    return layers


def build_model(policy: Policy):
    """The `onnx.ModelProto` of `policy`: observation (batch, obs_dim) float32 -> action (batch, 12) float32 [m]."""
    onnx = _import_onnx()
    from onnx import TensorProto, helper, numpy_helper

    def const(name, array):
        return numpy_helper.from_array(np.asarray(array), name=name)

    nodes, inits, x = [], [], INPUT_NAME
    for i, (weight, bias, act) in enumerate(_mlp_nodes(policy)):
        inits += [const(f"layer{i}.weight", weight), const(f"layer{i}.bias", bias)]
        # Gemm(transB=1) is torch's Linear: x @ W^T + b, with W stored (out, in) as in the policy file.
        nodes.append(helper.make_node("Gemm", [x, f"layer{i}.weight", f"layer{i}.bias"], [f"linear{i}"], transB=1))
        x = f"linear{i}"
        if act is not None:
            nodes.append(helper.make_node(act, [x], [f"hidden{i}"]))
            x = f"hidden{i}"
    a = policy.action_dim
    prior = policy.action_prior if policy.action_prior is not None else (policy.action_high + policy.action_low) / 2
    scale_up, scale_down = action_prior.scales(policy.action_low, policy.action_high, prior, policy.action_prior_map)
    # The MLP gives (loc, pre-softplus scale); the deterministic action uses loc only.
    inits += [const("loc.starts", np.array([0], np.int64)), const("loc.ends", np.array([a], np.int64)),
              const("loc.axes", np.array([1], np.int64)),
              const("action.prior", prior.astype(np.float32)), const("zero", np.zeros(1, np.float32)),
              const("action.scale_up", scale_up.astype(np.float32)),
              const("action.scale_down", scale_down.astype(np.float32)),
              const("action.low", policy.action_low.astype(np.float32)),
              const("action.high", policy.action_high.astype(np.float32))]
    # u = tanh(loc); action = prior + u (high - prior) for u >= 0, prior + u (prior - low) below (action_prior.py);
    # the box prior is the middle of the bounds, where both scales are the half range; the symmetric map scales both
    # sides by the far side's range, and the clip below ends it at the near bound.
    nodes += [helper.make_node("Slice", [x, "loc.starts", "loc.ends", "loc.axes"], ["loc"]),
              helper.make_node("Tanh", ["loc"], ["tanh_loc"]),
              helper.make_node("GreaterOrEqual", ["tanh_loc", "zero"], ["upward"]),
              helper.make_node("Where", ["upward", "action.scale_up", "action.scale_down"], ["scale"]),
              helper.make_node("Mul", ["tanh_loc", "scale"], ["scaled"]),
              helper.make_node("Add", ["scaled", "action.prior"], ["unclipped"]),
              # The piecewise map stays inside the bounds in exact arithmetic; the clip matches load_policy's.
              helper.make_node("Max", ["unclipped", "action.low"], ["above_low"]),
              helper.make_node("Min", ["above_low", "action.high"], [OUTPUT_NAME])]
    graph = helper.make_graph(
        nodes, "laelaps_dmc_policy",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", policy.obs_dim])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["batch", a])],
        initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="laelaps_dmc",
                              doc_string=f"Laelaps II trotting policy ({policy.task_name}): observation (batch, "
                                         f"{policy.obs_dim}) float32 -> action (batch, {a}) float32, metres")
    model.ir_version = IR_VERSION
    helper.set_model_props(model, metadata(policy))
    onnx.checker.check_model(model, full_check=True)
    return model


def metadata(policy: Policy) -> dict:
    """String metadata stored in the ONNX file (readable from onnxruntime's `get_modelmeta().custom_metadata_map`)."""
    trained = interface(policy.config.get("task_kwargs"), policy.task_name)
    return {
        "task_name": policy.task_name, "step": str(policy.step), "source": os.path.basename(policy.path),
        "obs_dim": str(policy.obs_dim), "action_dim": str(policy.action_dim),
        "observation_keys": json.dumps(list(policy.observation_keys)),
        "action_low": json.dumps(policy.action_low.tolist()), "action_high": json.dumps(policy.action_high.tolist()),
        "action_units": "m: (x0, y0, a) per leg, legs RF, RH, LF, LH" + (
            "; then N m/rad, N m s/rad: (Kp, Kv) of the hips, then of the knees" if trained["gains_in_action"] else ""),
        # How the robot must run it: the agent step [s], the action's legs and gains, the IMU history
        # (policy.INTERFACE_KWARGS).
        "interface": json.dumps(trained),
    }


def default_output(policy_path) -> str:
    """`./<policy file's stem>.onnx`: in the current directory, not beside the policy (which may be the repository's
    agents/)."""
    return os.path.join(os.curdir, os.path.splitext(os.path.basename(os.fspath(policy_path)))[0] + ".onnx")


def export(policy_path, output: str) -> Policy:
    """Writes the ONNX file of `policy_path` to `output`, creating its missing directories; returns the loaded
    Policy. Raises FileNotFoundError / ValueError (bad policy file; an output that is a directory or under a
    file)."""
    policy = load_policy(policy_path)
    cli.output_file("output", output)
    onnx = _import_onnx()
    onnx.save_model(build_model(policy), output)
    return policy


def max_difference(onnx_path: str, policy: Policy, observations: np.ndarray) -> float:
    """Largest |onnxruntime action - load_policy action| / max(1, |bound|) over the rows of `observations`
    (n, obs_dim): metres for the eq. (10) entries."""
    import onnxruntime as ort
    session = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    onnx_actions = session.run([OUTPUT_NAME], {INPUT_NAME: np.asarray(observations, np.float32)})[0]
    reference = np.stack([policy(row) for row in observations])
    # Per entry in units of max(1, |bound|): metres stay metres (bounds < 1 m), and a 16-number gains action's
    # stiffness (up to 5000 N m/rad, float32 spacing ~5e-4) is compared relative to its size.
    scale = np.maximum(1.0, np.maximum(np.abs(policy.action_low), np.abs(policy.action_high)))
    return float(np.max(np.abs(onnx_actions.astype(np.float64) - reference) / scale))


def random_observations(n: int, obs_dim: int, seed: int = 0) -> np.ndarray:
    """`n` float32 observations, standard normal: velocities ~1 m/s, rates ~1 rad/s, angles ~1 rad, i.e. wider than
    a trot's, so the tanh is checked in its linear and saturated parts."""
    return np.random.default_rng(seed).standard_normal((n, obs_dim)).astype(np.float32)


def check(onnx_path: str, policy: Policy, samples: int, tolerance: float, seed: int = 0) -> Optional[float]:
    """The max difference over `samples` random observations, or None without onnxruntime. ValueError above
    `tolerance`."""
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return None
    err = max_difference(onnx_path, policy, random_observations(samples, policy.obs_dim, seed))
    if not err <= tolerance:
        raise ValueError(f"{onnx_path}: onnxruntime differs from load_policy by {err:.3g} m, above --tolerance "
                         f"{tolerance:g} m")
    return err


# ================================================================================================== command line

def define_flags(fv: flags.FlagValues = flags.FLAGS) -> None:
    """Defines the tool's flags on `fv` (the global FLAGS when run as a module)."""
    flags.DEFINE_string("output", None, "ONNX file to write, its missing directories created (default: "
                        "./<policy file's stem>.onnx in the current directory)", flag_values=fv)
    flags.DEFINE_integer("check_samples", 1000, "random observations on which onnxruntime is compared with "
                         "load_policy after writing (0: no check)", flag_values=fv)
    flags.DEFINE_float("tolerance", TOLERANCE, "largest allowed |onnx - load_policy| action difference [m]",
                       flag_values=fv)


def main(argv):
    rest = cli.no_positional_args(argv, allowed=1)
    if not rest:
        raise cli.FlagError("give the policy file: python -m laelaps_dmc.export POLICY.pt --output policy.onnx")
    fv = flags.FLAGS
    cli.check(fv.check_samples >= 0, "check_samples", fv.check_samples, "an integer >= 0")
    cli.check(fv.tolerance > 0, "tolerance", fv.tolerance, "a positive number of metres")
    output = fv.output or default_output(rest[0])
    try:
        policy = export(rest[0], output)
    except RuntimeError as e:  # onnx missing
        raise cli.FlagError(str(e)) from None
    print(f"wrote {output}: {policy.task_name} policy (step {policy.step}), observation (batch, {policy.obs_dim}) "
          f"float32 -> action (batch, {policy.action_dim}) float32 [m]")
    if fv.check_samples:
        err = check(output, policy, fv.check_samples, fv.tolerance)
        if err is None:
            print("not checked: onnxruntime is not installed (pip install onnxruntime)")
        else:
            print(f"checked: onnxruntime matches load_policy within {err:.2g} m on {fv.check_samples} random "
                  "observations")
    return 0


if __name__ == "__main__":
    define_flags()
    cli.run(main)
