"""The batched MJX backend (`--backend mjx`): the control stack, energy, rewards and termination in JAX over
`assets/scene.xml` (`backend`, which gathers `model`, `control`, `energy`, `rewards`, `observations`, `step` and
`batched`), and its TorchRL environment and collector (`torchrl_env`). Needs the `mjx` extra.

`laelaps_dmc.mjx.<name>` reaches the backend's names as before the layer packages (`laelaps_dmc.mjx.BatchedTrot`);
they load on first use, so importing the package alone needs no jax.
"""

import importlib


def __getattr__(name):
    if name.startswith("__"):
        raise AttributeError(name)
    return getattr(importlib.import_module("laelaps_dmc.mjx.backend"), name)
