"""The paper's Fig. 2: the friction samples of one actuation unit and the fitted eq. (2), torque vs velocity.

matplotlib (Agg backend) is imported only when a plot is drawn, so reading, fitting and simulating do not need it.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from laelaps_dmc.friction.fit import FrictionFit


def plot_fit(path: str, velocity, torque, fit: FrictionFit, joint: str, title: Optional[str] = None) -> None:
    """Data and fitted eq. (2) (the paper's Fig. 2): torque vs velocity, both directions, excluded band in grey."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    velocity = np.asarray(velocity, dtype=float)
    torque = np.asarray(torque, dtype=float)
    used = np.abs(velocity) > fit.velocity_band
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    ax.plot(velocity[used], torque[used], "o", ms=4, color="tab:blue", label=f"samples (n={fit.n_samples})")
    if np.any(~used):
        ax.plot(velocity[~used], torque[~used], "x", ms=5, color="0.6",
                label=f"excluded, |q̇| ≤ {fit.velocity_band:g} rad/s (n={fit.n_excluded})")
    vmax = float(np.max(np.abs(velocity))) * 1.05
    for lo, hi in ((-vmax, -fit.velocity_band), (fit.velocity_band, vmax)):
        if hi > lo:
            v = np.linspace(lo, hi, 50)
            ax.plot(v, fit.predict(v), "-", color="tab:red", lw=2,
                    label=(f"τ = {fit.f1:.4g} q̇ + {fit.f2:.4g} sign(q̇),  R² = {fit.r2:.4f}" if lo < 0 else None))
    ax.axhline(0, color="0.8", lw=0.8)
    ax.axvline(0, color="0.8", lw=0.8)
    ax.set_xlabel("joint velocity q̇ [rad/s]")
    ax.set_ylabel("friction torque τ [N m]")
    ax.set_title(title or f"{joint} actuation unit friction model (eq. 2)")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
