"""The one guarded import of jax and MJX for the backend's modules (`backend` and what it gathers).

Every module of the backend takes `jax`, `jnp` and `mjx` from here, so importing any of them without the `mjx`
extra fails with the same message naming the install command, not a bare ModuleNotFoundError.
"""

try:
    import jax
    import jax.numpy as jnp
    from mujoco import mjx
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("laelaps_dmc.mjx.backend needs jax and mujoco-mjx: pip install 'laelaps_dmc[mjx]' "
                      f"(import failed: {e})") from e

__all__ = ["jax", "jnp", "mjx"]
