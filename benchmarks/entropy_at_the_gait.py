"""How much entropy can a tanh-squashed Gaussian policy keep while acting the tuned gait? SAC's automatic entropy
coefficient holds the policy's entropy at `target_entropy` (default -dim(A) = -12); if acting a gait needs less, the
coefficient pushes the policy away from it.

    python benchmarks/entropy_at_the_gait.py

The tuned gait (agents/tuned_gait/gait.json) sits at two corners of the eq. (10) box (x0 at its lower and a at its
upper bound on every leg). In the agent's [-1, 1] coordinates its deterministic action tanh(mu) = u needs
mu = atanh(u); the entropy of tanh(mu + sigma z) is the Gaussian's 0.5 log(2 pi e sigma^2) plus E[log(1 - tanh^2)]
per dimension (the change of variables SAC's log-probability uses), estimated here by Monte Carlo (2e5 samples,
seed 0), with u clipped to +-0.999.
"""

import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from laelaps_dmc import suite  # noqa: E402


def squashed_entropy(mu: np.ndarray, sigma: float, samples: int = 200_000, seed: int = 0) -> float:
    """Entropy [nats] of tanh(mu + sigma z), z ~ N(0, I), summed over the dimensions of `mu`."""
    z = np.random.default_rng(seed).standard_normal(samples)
    per_dim = [0.5 * np.log(2 * np.pi * np.e * sigma ** 2) + np.mean(np.log1p(-np.tanh(m + sigma * z) ** 2))
               for m in np.ravel(mu)]
    return float(np.sum(per_dim))


def main() -> int:
    spec = suite.load("laelaps", "trot_energy", task_kwargs={"random": 0}).action_spec()
    with open(os.path.join(ROOT, "agents", "tuned_gait", "gait.json")) as f:
        action = np.asarray(json.load(f)["action"], float)
    u = 2 * (action - spec.minimum) / (spec.maximum - spec.minimum) - 1
    mu = np.arctanh(np.clip(u, -0.999, 0.999))
    print(f"the tuned gait in [-1, 1] (one leg): x0 {u[0]:+.4f}, y0 {u[1]:+.4f}, a {u[2]:+.4f}")
    print("| pre-tanh std | entropy at the tuned gait [nats] | at the box centre [nats] |")
    print("|---|---|---|")
    for sigma in (0.1, 0.2, 0.4, 0.8):
        print(f"| {sigma} | {squashed_entropy(mu, sigma):.1f} | {squashed_entropy(np.zeros(12), sigma):.1f} |")
    print(f"SAC's default target entropy: -{len(u)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
