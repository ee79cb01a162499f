"""Intervals for means over a few seeded episodes: the percentile bootstrap of the mean, seeded and deterministic.

Single episodes of a trotting gait are chaotic (a 0.01 rad change of the initial yaw moves the CoT of one constant
action between 1.0 and 2.4), so every comparison in this package reports the mean over several seeded episodes
with a 95 % interval:

    from laelaps_dmc import statistics
    statistics.mean_interval([1.02, 1.10, 2.39, 1.21], seed=0)
    # {'mean': 1.43, 'low': 1.06, 'high': 2.0675, 'n': 4, 'confidence': 0.95, 'method': 'percentile bootstrap'}

The percentile bootstrap (Efron & Tibshirani 1993, ch. 13): resample the n values with replacement `resamples`
times, take the mean of each resample, report the (1 - c) / 2 and (1 + c) / 2 quantiles of those means. With few
episodes the interval is too narrow rather than too wide (it cannot reach beyond the observed values), so read it as
a lower bound on the uncertainty. `None` entries (an undefined CoT) are skipped and `n` says how many values remain.

Replicates (`clustered_mean_interval`): when each seed is run several times from slightly perturbed initial states,
the episodes of one seed share its initial yaw and are not independent draws. The cluster bootstrap (Davison &
Hinkley 1997, section 3.8) resamples whole seeds with replacement, so the interval is over seeds, while each seed's
replicates average over the chaotic branches a last-bit difference between machines would pick.
"""

from __future__ import annotations

from typing import Dict, Iterable, Optional

import numpy as np

DEFAULT_RESAMPLES = 10_000
DEFAULT_CONFIDENCE = 0.95


def _finite_values(values: Iterable) -> np.ndarray:
    """The non-None entries as floats (bools count 0 / 1); a NaN or infinity raises: reports never hold one."""
    out = np.array([float(v) for v in values if v is not None], dtype=float)
    if out.size and not np.all(np.isfinite(out)):
        raise ValueError(f"values contain NaN or infinity: {out[~np.isfinite(out)].tolist()}; use None for an "
                         "undefined value")
    return out


def check_settings(confidence: float, resamples: int) -> None:
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence={confidence!r} must lie strictly between 0 and 1 (e.g. 0.95)")
    if int(resamples) != resamples or resamples < 1:
        raise ValueError(f"resamples={resamples!r} must be an integer >= 1")


def bootstrap_mean_interval(values, confidence: float = DEFAULT_CONFIDENCE, resamples: int = DEFAULT_RESAMPLES,
                            seed: int = 0) -> Optional[tuple]:
    """(low, high): the percentile-bootstrap interval of the mean of `values`; None when no value is defined.

    Deterministic for a given `seed` (numpy's PCG64 generator). One value gives (v, v).
    """
    check_settings(confidence, resamples)
    x = _finite_values(values)
    if x.size == 0:
        return None
    if x.size == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(int(resamples), x.size))].mean(axis=1)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [alpha, 1.0 - alpha])
    return float(low), float(high)


def mean_interval(values, confidence: float = DEFAULT_CONFIDENCE, resamples: int = DEFAULT_RESAMPLES,
                  seed: int = 0) -> Dict:
    """{"mean", "low", "high", "n", "confidence", "method"} over the defined (non-None) `values`.

    With no defined value, mean / low / high are None and n is 0 (strict JSON: never NaN).
    """
    x = _finite_values(values)
    interval = bootstrap_mean_interval(x, confidence, resamples, seed)
    return {"mean": float(x.mean()) if x.size else None,
            "low": interval[0] if interval else None,
            "high": interval[1] if interval else None,
            "n": int(x.size), "confidence": float(confidence), "method": "percentile bootstrap"}


def clustered_mean_interval(groups, confidence: float = DEFAULT_CONFIDENCE, resamples: int = DEFAULT_RESAMPLES,
                            seed: int = 0) -> Dict:
    """`mean_interval` over seeds with replicates: `groups` is one list of values per seed.

    The mean is over every defined value; the interval resamples whole groups (a group with no defined value drops
    out). One value per group gives the same mean and interval as `mean_interval`.
    """
    check_settings(confidence, resamples)
    arrays = [_finite_values(g) for g in groups]
    arrays = [a for a in arrays if a.size]
    n = int(sum(a.size for a in arrays))
    out = {"mean": None, "low": None, "high": None, "n": n, "groups": len(arrays), "confidence": float(confidence),
           "method": "cluster bootstrap over seeds"}
    if not arrays:
        return out
    sums = np.array([a.sum() for a in arrays])
    counts = np.array([a.size for a in arrays], dtype=float)
    out["mean"] = float(sums.sum() / counts.sum())
    if len(arrays) == 1:  # one seed: no spread over seeds, so the plain bootstrap over its replicates
        out["low"], out["high"] = bootstrap_mean_interval(arrays[0], confidence, resamples, seed)
        return out
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(arrays), size=(int(resamples), len(arrays)))
    means = sums[idx].sum(axis=1) / counts[idx].sum(axis=1)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [alpha, 1.0 - alpha])
    out["low"], out["high"] = float(low), float(high)
    return out


def relative_change_interval(reference, treated, confidence: float = DEFAULT_CONFIDENCE,
                             resamples: int = DEFAULT_RESAMPLES, seed: int = 0) -> Dict:
    """mean(treated) / mean(reference) - 1 with its percentile-bootstrap interval, the two groups resampled
    independently (two independent sets of runs, e.g. the seeds of two rewards; the paper's "-37 %" of the CoT is
    such a change). {"mean", "low", "high", "n_reference", "n_treated", ...}; all None when either group has no
    defined value or the reference's mean is not positive.
    """
    check_settings(confidence, resamples)
    a, b = _finite_values(reference), _finite_values(treated)
    out = {"mean": None, "low": None, "high": None, "n_reference": int(a.size), "n_treated": int(b.size),
           "confidence": float(confidence), "method": "percentile bootstrap, groups resampled independently"}
    if not (a.size and b.size) or a.mean() <= 0.0:
        return out
    out["mean"] = float(b.mean() / a.mean() - 1.0)
    rng = np.random.default_rng(seed)
    ma = a[rng.integers(0, a.size, size=(int(resamples), a.size))].mean(axis=1)
    mb = b[rng.integers(0, b.size, size=(int(resamples), b.size))].mean(axis=1)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(mb / ma - 1.0, [alpha, 1.0 - alpha])
    out["low"], out["high"] = float(low), float(high)
    return out


def format_interval(stats: Dict, digits: int = 2, percent: bool = False) -> str:
    """`1.43 [1.06, 2.03]` (or `80 % [50 %, 100 %]`); `n/a` when undefined."""
    if stats.get("mean") is None:
        return "n/a"
    if percent:
        return (f"{100 * stats['mean']:.0f} % [{100 * stats['low']:.0f}, {100 * stats['high']:.0f}]")
    return f"{stats['mean']:.{digits}f} [{stats['low']:.{digits}f}, {stats['high']:.{digits}f}]"
