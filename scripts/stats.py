"""The statistics of the results pipeline (drawn in scripts/report.py): each written once, used by scripts/plot.py,
scripts/report.py, scripts/parity.py and scripts/same_learning.py.

- bootstrap_ci: a 95% stratified-bootstrap CI (rliable, RESAMPLES = 2,000 resamples, fixed random state) of a
  statistic;
- probability_of_improvement (rliable's, ties half) and iqm, the statistics it is taken of across tasks;
- probability_with_ci: P(a seed of x ends above a seed of y), with its CI where each has enough seeds, as an
  Estimate, which keeps the scores it was drawn from;
- resampled, redrawn_bounds and may_cross: the same bootstrap again under other seeds (vectorised), and whether
  a bound lies within its own noise of a rule's threshold, for the rules' answers at their edge (report.py);
- interval: a group of finals' CI of the mean from MIN_SEEDS_FOR_CI seeds, else the seeds' range;
- welch: the difference of two means, with Welch's 95% t-interval and two-sided p-value.

Scores are (runs x tasks) arrays, as rliable takes them. rliable and scipy are imported where they are used, as
they are the plot extra's.
"""

import numpy as np

MIN_SEEDS_FOR_CI = 5  # below this, a bootstrap of so few values is no 95% interval
RESAMPLES = 2000  # every interval the pages print: bootstrap_ci's, under seed 0
# may_cross: a bound is within its bootstrap's noise of a threshold unless the count of resamples that would have
# to cross its quantile for it to reach the threshold is this many binomial standard deviations of that count away.
NOISE_SDS = 5


def bootstrap_ci(statistic, *scores: np.ndarray) -> tuple[float, float]:
    """The 95% stratified-bootstrap CI (rliable, RESAMPLES resamples, fixed random state) of a statistic of a
    (runs x tasks) score matrix, or of two of them, resampled independently (for a comparison).

    rliable 1.2's StratifiedBootstrap draws its resamples from numpy's global generator and never reads a
    random_state it is given, so the same scores got another interval on each call (in the 3rd-4th digit):
    the global generator is seeded here, and put back after, to make an interval a function of its scores."""
    from rliable import library as rly  # the plot extra's; only needed for intervals

    outside = np.random.get_state()
    np.random.seed(0)
    try:
        _, ci = rly.get_interval_estimates({"scores": scores[0] if len(scores) == 1 else scores}, statistic,
                                           reps=RESAMPLES)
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


class Estimate(tuple):
    """(estimate, low, high), a statistic and its bootstrap_ci, which unpacks as that tuple, with what it was drawn
    from: the statistic's name in MANY ("probability_of_improvement" or "mean") and the score matrices, so that its
    bounds can be drawn again under other seeds (redrawn_bounds)."""

    def __new__(cls, values: tuple[float, float, float], statistic: str, scores: tuple[np.ndarray, ...]):
        made = super().__new__(cls, values)
        made.statistic, made.scores = statistic, scores
        return made


def probability_with_ci(x: np.ndarray, y: np.ndarray, min_seeds: int = MIN_SEEDS_FOR_CI) -> Estimate:
    """P(a seed of x ends above a seed of y) (x, y: (seeds, tasks); over several tasks, the per-task chances
    averaged), with its 95% stratified-bootstrap CI where each has min_seeds seeds (else nan)."""
    low = high = float("nan")
    if min(len(x), len(y)) >= min_seeds:
        low, high = bootstrap_ci(probability_of_improvement, x, y)
    return Estimate((float(probability_of_improvement(x, y)[0]), low, high), "probability_of_improvement", (x, y))


# The statistics resampled() computes of many resamples at once, (resamples x runs x tasks) each: the same numbers
# as probability_of_improvement's and the mean's of each resample.
MANY = {"probability_of_improvement": lambda x, y: ((x[:, :, None, :] > y[:, None, :, :])
                                                    + 0.5 * (x[:, :, None, :] == y[:, None, :, :])).mean(axis=(1, 2))
                                                   .mean(axis=1),
        "mean": lambda x: x.mean(axis=(1, 2))}


def resampled(statistic: str, *scores: np.ndarray, seed: int, resamples: int = RESAMPLES) -> np.ndarray:
    """The statistic (a name in MANY) of each of bootstrap_ci's resamples under np.random.seed(seed): the same
    bootstrap, vectorised (rliable calls the statistic once a resample). Each array's runs are drawn with
    replacement within each task, the arrays independently; where every array has as many runs, the indices are
    drawn from numpy's global generator in rliable's order (a resample's indices of x, then of y), so that seed 0
    gives bootstrap_ci's own resamples (tests/test_stats.py checks the bounds they give); otherwise from a
    generator of the seed, the same draw another way. numpy's global state is put back after."""
    sizes, cells = {array.shape[0] for array in scores}, [array.size for array in scores]
    chunk = max(1, 2_000_000 // sum(cells))  # resamples a step: memory stays bounded
    outside, generator = np.random.get_state(), np.random.default_rng(seed)
    np.random.seed(seed)
    try:
        values = []
        for done in range(0, resamples, chunk):
            reps = min(chunk, resamples - done)
            if len(sizes) == 1:
                drawn = np.split(np.random.randint(0, scores[0].shape[0], (reps, sum(cells))), np.cumsum(cells)[:-1],
                                 axis=1)
            else:
                drawn = [generator.integers(0, array.shape[0], (reps, array.size)) for array in scores]
            values.append(MANY[statistic](*(array[index.reshape(reps, *array.shape), np.arange(array.shape[1])]
                                            for array, index in zip(scores, drawn))))
    finally:
        np.random.set_state(outside)
    return np.concatenate(values)


def redrawn_bounds(statistic: str, *scores: np.ndarray, seeds: range,
                   resamples: int = RESAMPLES) -> np.ndarray:
    """bootstrap_ci's 95% CI of the statistic drawn again under each seed, with `resamples` resamples: a (seeds x 2)
    array of (low, high), the 2.5th and 97.5th percentiles of resampled() (numpy's linear interpolation, as arch's
    percentile interval takes them). How far a bound moves from seed to seed is the bootstrap's own noise."""
    return np.array([np.percentile(resampled(statistic, *scores, seed=seed, resamples=resamples), [2.5, 97.5])
                     for seed in seeds])


def may_cross(values: np.ndarray, side: str, threshold: float) -> bool:
    """Whether a bootstrap's bound (side "low", its 2.5th percentile, or "high", its 97.5th) of these resampled
    values could lie on the other side of the threshold under another seed of the same number of resamples: unless
    the count of values at or past the threshold is NOISE_SDS binomial standard deviations from the count that
    puts the quantile there. A rule reads "low > threshold" and "high < threshold"."""
    share = np.mean(values <= threshold) if side == "low" else np.mean(values < threshold)
    quantile = 0.025 if side == "low" else 0.975
    spread = np.sqrt(max(share * (1 - share), quantile * (1 - quantile)) / len(values))
    return bool(abs(share - quantile) < NOISE_SDS * spread)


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
