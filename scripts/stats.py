"""The statistics of the results pipeline (drawn in scripts/report.py): each written once, used by scripts/plot.py,
scripts/report.py, scripts/parity.py and scripts/same_learning.py.

- bootstrap_ci: a 95% stratified-bootstrap CI (rliable's, RESAMPLES = 2,000 resamples, fixed random state) of a
  statistic: rliable's resamples, drawn as rliable draws them, and the statistic of all of them at once;
- probability_of_improvement (rliable's, ties half), iqm and mean, the statistics it is taken of;
- probability_with_ci: P(a seed of x ends above a seed of y), with its CI where each has enough seeds, as an
  Estimate, which keeps the scores it was drawn from;
- resampled, redrawn_bounds and may_cross: the bootstrap's resamples under any seed (vectorised), and whether a
  bound lies within its own noise of a rule's threshold, for the rules' answers at their edge (report.py);
- interval: a group of finals' CI of the mean from MIN_SEEDS_FOR_CI seeds, else the seeds' range;
- welch: the difference of two means, with Welch's 95% t-interval and two-sided p-value.

Scores are (runs x tasks) arrays, as rliable takes them. rliable and scipy are imported where they are used, as
they are the plot extra's. tests/test_stats.py checks every interval against rliable's own.
"""

import numpy as np

MIN_SEEDS_FOR_CI = 5  # below this, a bootstrap of so few values is no 95% interval
RESAMPLES = 2000  # every interval the pages print: bootstrap_ci's, under seed 0
CHUNK_CELLS = 2_000_000  # resampled() takes as many resamples a step as keep its drawn scores to about this many
# The percentiles of a 95% interval as arch (rliable's bootstrap) takes them, 100 alpha and 100 (1 - alpha) with
# alpha = (1 - 0.95) / 2: in floating point the lower is a hair above 2.5, and so each bound is arch's to its last digit.
ALPHA = (1.0 - 0.95) / 2
PERCENTILES = [100 * ALPHA, 100 * (1.0 - ALPHA)]
# may_cross: a bound is within its bootstrap's noise of a threshold unless the count of resamples that would have
# to cross its quantile for it to reach the threshold is this many binomial standard deviations of that count away.
NOISE_SDS = 5


def bootstrap_ci(statistic, *scores: np.ndarray) -> tuple[float, float]:
    """The 95% stratified-bootstrap CI of a statistic (probability_of_improvement, iqm or mean) of a (runs x tasks)
    score matrix, or of two of them, resampled independently (for a comparison): rliable 1.2's percentile interval
    of RESAMPLES resamples, drawn from numpy's global generator in rliable's order under seed 0 (resampled).

    rliable calls the statistic once a resample, from Python: 2,000 calls an interval made the pages' intervals
    most of report.py's time. rliable 1.2 also never reads a random_state it is given, so the same scores got
    another interval on each call; seeding its global generator makes an interval a function of its scores."""
    name = getattr(statistic, "__name__", None)
    if name not in MANY or globals()[name] is not statistic:  # the function itself, not another of its name
        raise ValueError(f"bootstrap_ci: no vectorised form of {statistic!r}; it has {', '.join(MANY)}")
    low, high = np.percentile(resampled(name, *scores, seed=0), PERCENTILES)
    return float(low), float(high)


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


def mean(scores: np.ndarray) -> np.ndarray:
    """The mean of (runs x tasks) scores, as the one-metric array rliable's interval estimates take."""
    return np.array([scores.mean()])


class Estimate(tuple):
    """(estimate, low, high), a statistic and its bootstrap_ci, which unpacks as that tuple, with what it was drawn
    from: the statistic's name in MANY ("probability_of_improvement", "iqm" or "mean") and the score matrices, so that its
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


def iqm_of_many(scores: np.ndarray) -> np.ndarray:
    """iqm of each of (resamples x runs x tasks) scores: scipy's trim_mean (rliable's aggregate_iqm), row by row,
    whose partition and sum of the middle half it repeats in the same order."""
    flat = scores.reshape(len(scores), -1)
    cut = int(0.25 * flat.shape[1])  # trim_mean's lower cut; the upper is as many from the top
    return np.partition(flat, (cut, flat.shape[1] - cut - 1), axis=1)[:, cut:flat.shape[1] - cut].mean(axis=1)


# The statistics resampled() computes of many resamples at once, (resamples x runs x tasks) each, by the name of
# the function whose numbers they are, resample by resample.
MANY = {"probability_of_improvement": lambda x, y: ((x[:, :, None, :] > y[:, None, :, :])
                                                    + 0.5 * (x[:, :, None, :] == y[:, None, :, :])).mean(axis=(1, 2))
                                                   .mean(axis=1),
        "iqm": iqm_of_many,
        "mean": lambda x: x.mean(axis=(1, 2))}


def resampled(statistic: str, *scores: np.ndarray, seed: int, resamples: int = RESAMPLES) -> np.ndarray:
    """The statistic (a name in MANY) of each of rliable's resamples under np.random.seed(seed): each array's runs
    drawn with replacement within each task, the arrays independently, from numpy's global generator in rliable's
    order (a resample's indices of the first array, then of the next). Where every array has as many runs, one
    draw holds many resamples' indices (the same numbers, as numpy draws them in turn); otherwise each resample
    draws its own, as rliable does. numpy's global state is put back after."""
    if any(array.ndim != 2 for array in scores):
        raise ValueError(f"resampled: scores are (runs x tasks) arrays, got shapes {[array.shape for array in scores]}")
    sizes, cells = {array.shape[0] for array in scores}, [array.size for array in scores]
    chunk = max(1, CHUNK_CELLS // sum(cells))  # resamples a step: memory stays bounded
    outside = np.random.get_state()
    np.random.seed(seed)
    try:
        values = []
        for done in range(0, resamples, chunk):
            reps = min(chunk, resamples - done)
            if len(sizes) == 1:
                drawn = np.split(np.random.randint(0, scores[0].shape[0], (reps, sum(cells))), np.cumsum(cells)[:-1],
                                 axis=1)
            else:
                drawn = [np.array(draws) for draws in zip(*(
                    [np.random.randint(0, array.shape[0], array.size) for array in scores] for _ in range(reps)))]
            values.append(MANY[statistic](*(array[index.reshape(reps, *array.shape), np.arange(array.shape[1])]
                                            for array, index in zip(scores, drawn))))
    finally:
        np.random.set_state(outside)
    return np.concatenate(values)


def redrawn_bounds(statistic: str, *scores: np.ndarray, seeds: range,
                   resamples: int = RESAMPLES) -> np.ndarray:
    """bootstrap_ci's 95% CI of the statistic drawn again under each seed, with `resamples` resamples: a (seeds x 2)
    array of (low, high), the PERCENTILES of resampled() (numpy's linear interpolation, as arch's
    percentile interval takes them). How far a bound moves from seed to seed is the bootstrap's own noise."""
    return np.array([np.percentile(resampled(statistic, *scores, seed=seed, resamples=resamples), PERCENTILES)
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
        low, high = bootstrap_ci(mean, finals[:, None])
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
