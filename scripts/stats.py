"""The statistics of the results pipeline (drawn in scripts/report.py): each written once, used by scripts/plot.py,
scripts/report.py, scripts/parity.py and scripts/same_learning.py.

- bootstrap_ci: a 95% stratified-bootstrap CI (rliable, 2,000 resamples, fixed random state) of a statistic;
- probability_of_improvement (rliable's, ties half) and iqm, the statistics it is taken of across tasks;
- probability_with_ci: P(a seed of x ends above a seed of y), with its CI where each has enough seeds;
- interval: a group of finals' CI of the mean from MIN_SEEDS_FOR_CI seeds, else the seeds' range;
- welch: the difference of two means, with Welch's 95% t-interval and two-sided p-value.

Scores are (runs x tasks) arrays, as rliable takes them. rliable and scipy are imported where they are used, as
they are the plot extra's.
"""

import numpy as np

MIN_SEEDS_FOR_CI = 5  # below this, a bootstrap of so few values is no 95% interval


def bootstrap_ci(statistic, *scores: np.ndarray) -> tuple[float, float]:
    """The 95% stratified-bootstrap CI (rliable, 2,000 resamples, fixed random state) of a statistic of a
    (runs x tasks) score matrix, or of two of them, resampled independently (for a comparison).

    rliable 1.2's StratifiedBootstrap draws its resamples from numpy's global generator and never reads a
    random_state it is given, so the same scores got another interval on each call (in the 3rd-4th digit):
    the global generator is seeded here, and put back after, to make an interval a function of its scores."""
    from rliable import library as rly  # the plot extra's; only needed for intervals

    outside = np.random.get_state()
    np.random.seed(0)
    try:
        _, ci = rly.get_interval_estimates({"scores": scores[0] if len(scores) == 1 else scores}, statistic,
                                           reps=2000)
    finally:
        np.random.set_state(outside)
    return float(ci["scores"][0, 0]), float(ci["scores"][1, 0])


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """rliable's probability of improvement of (runs x tasks) scores x over y, as the one-metric array its
    interval estimates take: per task the chance that a run of x beats a run of y, ties counted half (the
    Mann-Whitney U over n m), averaged over tasks. In numpy, as rliable's one scipy call a task makes each
    2,000-resample interval take seconds."""
    x, y = x[:, None, :], y[None, :, :]  # every pair of runs, task by task
    return np.array([((x > y) + 0.5 * (x == y)).mean(axis=(0, 1)).mean()])


def iqm(scores: np.ndarray) -> np.ndarray:
    """rliable's interquartile mean of (runs x tasks) scores (the top and bottom quarter dropped), as the
    one-metric array its interval estimates take."""
    from rliable import metrics  # the plot extra's; only needed here

    return np.array([metrics.aggregate_iqm(scores)])


def probability_with_ci(x: np.ndarray, y: np.ndarray, min_seeds: int = MIN_SEEDS_FOR_CI) -> tuple[float, float, float]:
    """P(a seed of x ends above a seed of y) (x, y: (seeds, tasks); over several tasks, the per-task chances
    averaged), with its 95% stratified-bootstrap CI where each has min_seeds seeds (else nan)."""
    low = high = float("nan")
    if min(len(x), len(y)) >= min_seeds:
        low, high = bootstrap_ci(probability_of_improvement, x, y)
    return float(probability_of_improvement(x, y)[0]), low, high


def interval(finals: np.ndarray) -> tuple[float, float, str]:
    """(low, high, what it is) for a group's finals: a 95% stratified-bootstrap CI of the mean (rliable)
    from MIN_SEEDS_FOR_CI seeds on, the range of the seeds below that, nothing for one seed."""
    if len(finals) >= MIN_SEEDS_FOR_CI:
        low, high = bootstrap_ci(lambda scores: np.array([scores.mean()]), finals[:, None])
        return low, high, f"95% CI (rliable bootstrap, {len(finals)} seeds)"
    if len(finals) > 1:
        return float(finals.min()), float(finals.max()), f"range of the {len(finals)} seeds (too few for a CI)"
    return float("nan"), float("nan"), "none (1 seed)"


def welch(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float, float]:
    """mean(a) - mean(b), its Welch 95% t-interval, and the two-sided p-value of a zero difference."""
    from scipy import stats

    diff = a.mean() - b.mean()
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    dof = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    half = stats.t.ppf(0.975, dof) * np.sqrt(va + vb)
    return diff, diff - half, diff + half, float(stats.ttest_ind(a, b, equal_var=False).pvalue)
