"""Aggregates over training seeds with `rliable` (Agarwal et al., NeurIPS 2021), and episode counts.

`iqm` is rliable's interquartile mean (`metrics.aggregate_iqm`:
`scipy.stats.trim_mean(x, 0.25)`, the mean of what is left once a quarter of
the values, rounded down, is cut from each end).  `stratified_bootstrap_cis`
is rliable's stratified bootstrap (`library.get_interval_estimates`, percentile
method): each task's runs resampled with replacement within the task, the mean
and the IQM taken over every task's resampled runs, their 2.5 and 97.5
percentiles the intervals.  A metric of a seed study is one task, so the strata
are one and the bootstrap resamples seeds.  With one seed there is nothing to
resample: the interval is [v, v] and `summarize` says so.
`episodes_for_half_width` is the arithmetic behind the study summary's episode
counts (Wilson's score interval), which rliable does not have.

rliable is the optional extra `study` (`pip install 'skillswitch[study]'`),
imported only where a statistic is taken.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from skillswitch.errors import SkillswitchError

Z95 = 1.959963984540054       # the normal's 97.5 percentile: two-sided 95%
# rliable's default is 50,000 resamples: 13 s a metric here, and a summary has some fifty metrics.  A study
# has few seeds (five seeds have 126 distinct resamples), whose bootstrap distribution is small and discrete:
# 2,000 resamples put its 2.5 and 97.5 percentiles where the exact distribution has them (tests/test_study.py)
# in 0.5 s a metric.
BOOTSTRAP_REPS = 2_000
BOOTSTRAP_SEED = 0            # the intervals of one table are the same on every run


def rliable_modules():
    """rliable's `library` and `metrics` modules, or one error line saying how to install them."""
    try:
        from rliable import library, metrics
    except (ImportError, TypeError):   # TypeError: arch < 8, which rliable 1.2 needs, fails to import on pandas 3
        raise SkillswitchError("the study statistics need rliable and pandas < 3: "
                               "pip install 'skillswitch[study]'") from None
    return library, metrics


def _runs_by_tasks(scores: Sequence[float] | np.ndarray) -> np.ndarray:
    scores = np.asarray(scores, dtype=float)
    return scores[:, None] if scores.ndim == 1 else scores


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """The interquartile mean of every value (rliable's `aggregate_iqm`)."""
    _, metrics = rliable_modules()
    return float(metrics.aggregate_iqm(_runs_by_tasks(values)))


def stratified_bootstrap_cis(scores: Sequence[float] | np.ndarray, reps: int = BOOTSTRAP_REPS, level: float = 0.95,
                             seed: int = BOOTSTRAP_SEED) -> dict[str, tuple[float, float]]:
    """rliable's percentile intervals ({"mean": (lo, hi), "iqm": (lo, hi)}) of `scores` (runs, tasks; a 1-D
    array is one task): every task's runs resampled with replacement within it, `reps` times."""
    library, metrics = rliable_modules()
    statistics = lambda s: np.array([metrics.aggregate_mean(s), metrics.aggregate_iqm(s)])
    # rliable's StratifiedBootstrap draws its resamples from numpy's global RNG (np.random.choice), whatever
    # random_state it is given: seed that for the call, and give the caller's state back after it
    caller_state = np.random.get_state()
    np.random.seed(seed)
    try:
        _, intervals = library.get_interval_estimates({"scores": _runs_by_tasks(scores)}, statistics, reps=reps,
                                                      confidence_interval_size=level)
    finally:
        np.random.set_state(caller_state)
    (mean_lo, iqm_lo), (mean_hi, iqm_hi) = intervals["scores"]
    return {"mean": (float(mean_lo), float(mean_hi)), "iqm": (float(iqm_lo), float(iqm_hi))}


def summarize(per_seed: Sequence[float | None]) -> dict:
    """A metric over seeds: its per-seed values (None where a seed has none), their mean, IQM and 95%
    stratified-bootstrap intervals of the mean (`ci95`) and of the IQM (`iqm_ci95`), over the seeds
    with a value."""
    values = np.array([v for v in per_seed if v is not None], dtype=float)
    out = {"per_seed": list(per_seed), "mean": None, "iqm": None, "ci95": None, "iqm_ci95": None,
           "seeds_with_value": int(len(values))}
    if not len(values):
        return out
    out.update(mean=float(values.mean()), iqm=iqm(values))
    if len(values) == 1:   # nothing to resample: a degenerate interval, said so
        out.update(ci95=[out["mean"], out["mean"]], iqm_ci95=[out["iqm"], out["iqm"]],
                   note="one seed: no interval (ci95 is [v, v])")
    else:
        intervals = stratified_bootstrap_cis(values)
        out.update(ci95=list(intervals["mean"]), iqm_ci95=list(intervals["iqm"]))
    return out


def wilson_half_width(rate: float, n: int, z: float = Z95) -> float:
    """Half the width of Wilson's score interval of a rate `rate` seen in `n` trials."""
    return z / (1 + z * z / n) * math.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n))


def episodes_for_half_width(rate: float, half_width: float = 0.05, z: float = Z95) -> int:
    """The fewest episodes whose Wilson interval of `rate` is at most +-`half_width`."""
    n = 1
    while wilson_half_width(rate, n, z) > half_width:
        n += 1
    return n


__all__ = ["episodes_for_half_width", "iqm", "rliable_modules", "stratified_bootstrap_cis", "summarize",
           "wilson_half_width"]
