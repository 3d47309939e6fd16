"""Statistics over seeds: medians with failures as infinity, bootstrap confidence intervals, and the
one-sided tests of censored trials-to-success that `compare` judges a control cell by."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np


def trials_or_inf(trials_to_success: Sequence[int | None]) -> np.ndarray:
    """Trials-to-success per seed, a seed that never succeeded counting as infinitely many."""
    return np.array([math.inf if t is None else float(t) for t in trials_to_success])


def censored_trials(trials_to_success: int | None, max_trials: int) -> float:
    """A control run's score, lower being better, as `compare` and `leaderboard` rank it: its
    trials to success; a run that never succeeded scores its trial budget plus one (finite, so a
    median over seeds exists, and worse than any success within the budget)."""
    return float(trials_to_success) if trials_to_success is not None else float(max_trials + 1)


def median(values: np.ndarray) -> float:
    """The median; infinite unless more than half of the values are finite."""
    return float(np.median(values)) if len(values) else math.inf


def bootstrap_median_ci(
    values: np.ndarray, confidence: float = 0.95, resamples: int = 10_000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap interval of the median (resampling seeds with replacement).

    Quantiles take observed medians ('lower'/'higher'), never interpolating, so infinite
    medians give an infinite bound rather than NaN.
    """
    if len(values) == 0:
        return math.inf, math.inf
    rng = np.random.default_rng(seed)
    samples = rng.choice(values, size=(resamples, len(values)), replace=True)
    medians = np.median(samples, axis=1)
    alpha = 1.0 - confidence
    low = float(np.quantile(medians, alpha / 2, method="lower"))
    high = float(np.quantile(medians, 1 - alpha / 2, method="higher"))
    return low, high


def trace(durations: Sequence[float], tau: float = 0.2) -> np.ndarray:
    """The smoothed trial-length trace of eq 5.2, t(n) = (1 - tau) t(n - 1) + tau d(n), tau = 0.2
    as in the thesis's plots. The thesis leaves t(0) open; here t(0) = d(1), so the trace starts at
    the first trial's length instead of rising from zero."""
    d = np.asarray(durations, dtype=float)
    out = np.empty_like(d)
    t = d[0] if len(d) else 0.0
    for n, value in enumerate(d):
        t = (1.0 - tau) * t + tau * value
        out[n] = t
    return out


#: What identifies a control run's outcome apart from its seed: two runs of one plant, learner and
#: settings with the same values of these metrics are the same run (a deterministic learner).
FINGERPRINT = ("trials", "trials_to_success", "total_steps", "flops", "best_duration_s")


def outcome_key(metrics: Mapping[str, Any]) -> tuple[Any, ...]:
    """A run's outcome apart from its seed: the FINGERPRINT metrics of a result document's
    `metrics` or of a summary row (whose values are text: numbers are compared as numbers, a
    blank or None trials_to_success as "never")."""
    out = []
    for key in FINGERPRINT:
        value = metrics.get(key)
        if value is None or value == "":
            out.append(None)
        else:
            number = float(value)
            out.append(int(number) if number.is_integer() and key != "best_duration_s" else number)
    return tuple(out)


def deterministic(runs: Sequence[tuple[int, tuple[Any, ...]]]) -> bool:
    """True when a group of runs (same plant, learner and settings), given as (seed, outcome_key)
    pairs, is one run repeated: at least two distinct seeds, and every outcome_key the same. Its
    result does not depend on the seed (e.g. `simplex` from its fixed perturbed start), so tables
    report it as one run, not as many seeds. One seed proves nothing: False."""
    return len({seed for seed, _ in runs}) >= 2 and len({f for _, f in runs}) == 1


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a success rate (successes out of n); (0, 1) when n is 0.
    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or n successes."""
    if n <= 0:
        return 0.0, 1.0
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


#: The resolution of a training table's final error (medians.md, the reproduction report): a
#: final error below it is "converged" and shows as "< 1e-12"; ratios are not taken between such
#: values. Why 1e-12: every shipped task's targets are O(1) or smaller (sin, abs, xor's 0.1/0.9,
#: the encoder's 0/1, simpole's state changes over 0.02 s), so its error scale, the error of an
#: untrained network, is at most O(1). float64 resolves a residual y - t only to about eps |t|
#: (eps = 2.2e-16), so the error, a mean of squared residuals, bottoms out near eps^2 ~ 5e-32, and
#: between that and ~1e-12 the level a run stops at is set by its optimizer's tolerances relative
#: to eps (lnsrch's TOLX = 4 eps leaves bfgslnsrch near 1e-15, rprop's smallest step near 1e-13),
#: not by how well it trains: the shipped table had ratios of 1e16 and more between such levels.
#: 1e-12 is about 5000 eps relative to a unit error scale: a network that far down reproduces its
#: targets to an RMS residual below 1e-6 of their scale, which no task here tells from exact. The
#: shipped medians leave a gap around it (none between 4.3e-13 and 1.8e-10, the latter gdmom still
#: descending on xor), so the floor does not split a cluster of round-off levels.
CONVERGED_FLOOR = 1e-12


def converged(value: float, floor: float = CONVERGED_FLOOR) -> bool:
    """A final error below the table's resolution (see CONVERGED_FLOOR)."""
    return math.isfinite(value) and value < floor


def at_floor(value: float, floor: float = CONVERGED_FLOOR) -> float:
    """A final error as tables compare it: values below the floor are all the floor."""
    return max(value, floor) if not math.isnan(value) else math.inf


def median_ratio(new: np.ndarray | float, base: np.ndarray | float) -> np.ndarray | float:
    """new / base of two medians (elementwise), infinite medians (runs that mostly failed)
    included: both infinite is 1 (no change), only base infinite 0, only new infinite +inf."""
    new, base = np.asarray(new, dtype=float), np.asarray(base, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = new / base
    ratio = np.where(np.isinf(new) & np.isinf(base), 1.0, ratio)
    ratio = np.where(np.isinf(base) & np.isfinite(new), 0.0, ratio)
    return float(ratio) if ratio.ndim == 0 else ratio


def bootstrap_ratio_ci(
    base: np.ndarray, new: np.ndarray, paired: bool, confidence: float = 0.95, resamples: int = 10_000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap interval of median(new) / median(base) (`median_ratio`).

    `paired` (the same seeds on both sides, `base[i]` and `new[i]` of one seed) resamples seeds
    jointly, which removes the between-seed variation the two sides share; otherwise each side is
    resampled on its own. Quantiles take observed ratios, as `bootstrap_median_ci`.
    """
    if len(base) == 0 or len(new) == 0:
        return 0.0, math.inf
    rng = np.random.default_rng(seed)
    index_base = rng.integers(0, len(base), size=(resamples, len(base)))
    index_new = index_base if paired else rng.integers(0, len(new), size=(resamples, len(new)))
    ratios = median_ratio(np.median(new[index_new], axis=1), np.median(base[index_base], axis=1))
    alpha = 1.0 - confidence
    return (float(np.quantile(ratios, alpha / 2, method="lower")),
            float(np.quantile(ratios, 1 - alpha / 2, method="higher")))


class OneSided(NamedTuple):
    """The two one-sided p-values of a test of new against base: that new is worse, that it is better."""

    worse: float
    better: float


def fisher_rates(base_successes: int, base_runs: int, new_successes: int, new_runs: int) -> OneSided:
    """Fisher's exact test of two success counts (the hypergeometric tail given the table's
    margins, exact at any number of seeds), one-sided each way: `worse` is the probability of as
    few new successes as seen if both sides had one success rate."""
    from scipy.stats import fisher_exact

    table = [[base_successes, base_runs - base_successes], [new_successes, new_runs - new_successes]]
    return OneSided(float(fisher_exact(table, alternative="greater").pvalue),
                    float(fisher_exact(table, alternative="less").pvalue))


def logrank_trials(base_trials: Sequence[float], base_succeeded: Sequence[bool],
                   new_trials: Sequence[float], new_succeeded: Sequence[bool]) -> OneSided:
    """The log-rank test (Mantel 1966; `scipy.stats.logrank`, its normal approximation) of trials to
    success right-censored where no success came (`trials` is then the trial budget), one-sided
    each way: `worse` tests that new's rate of success per trial at risk is lower than base's.
    Success is the event, so a later or lost success is worse. With no information (no success on
    either side, or every success at one trial count with nobody left at risk) both are 1."""
    from scipy.stats import CensoredData, logrank

    def data(trials: Sequence[float], succeeded: Sequence[bool]) -> CensoredData:
        t, ok = np.asarray(trials, dtype=float), np.asarray(succeeded, dtype=bool)
        return CensoredData(uncensored=t[ok], right=t[~ok])

    new, base = data(new_trials, new_succeeded), data(base_trials, base_succeeded)
    with np.errstate(invalid="ignore", divide="ignore"):
        worse, better = (float(logrank(new, base, alternative=a).pvalue) for a in ("less", "greater"))
    return OneSided(1.0, 1.0) if math.isnan(worse) else OneSided(worse, better)
