"""scripts/stats.py: the bootstrap intervals, a function of their scores alone, and rliable's probability of
improvement."""

import sys

import numpy as np
import pytest

from conftest import REPO

sys.path.insert(0, str(REPO / "scripts"))
import stats  # noqa: E402


def test_an_interval_is_a_function_of_its_scores_whatever_numpy_drew_before():
    finals = np.array([2646.1, 1503.0, 2621.2, 2651.0, 2549.4])
    first = stats.interval(finals)
    np.random.seed(12345)  # rliable resamples from numpy's global generator; another draw came before
    np.random.random(7)
    after = np.random.get_state()[1].copy()
    assert stats.interval(finals) == first
    assert stats.bootstrap_ci(stats.probability_of_improvement, finals[:, None], finals[::-1, None] - 500) == \
        stats.bootstrap_ci(stats.probability_of_improvement, finals[:, None], finals[::-1, None] - 500)
    assert (np.random.get_state()[1] == after).all()  # and the caller's generator is left as it was


def test_probability_of_improvement_is_rliables_ties_half():
    from rliable import metrics

    generator = np.random.default_rng(0)
    x, y = generator.integers(0, 4, size=(5, 3)).astype(float), generator.integers(0, 4, size=(7, 3)).astype(float)
    assert stats.probability_of_improvement(x, y)[0] == pytest.approx(metrics.probability_of_improvement(x, y))
    assert stats.probability_of_improvement(np.ones((2, 1)), np.ones((3, 1)))[0] == 0.5


def rliables_interval(statistic, *scores, seed=0):
    from rliable import library as rly

    outside = np.random.get_state()
    np.random.seed(seed)  # rliable 1.2 draws from numpy's global generator
    try:
        _, ci = rly.get_interval_estimates({"s": scores if len(scores) > 1 else scores[0]}, statistic,
                                           reps=stats.RESAMPLES)
    finally:
        np.random.set_state(outside)
    return ci["s"][:, 0]


@pytest.mark.parametrize("statistic, shapes", [
    (stats.probability_of_improvement, [(5, 3), (5, 3)]), (stats.probability_of_improvement, [(5, 1), (7, 1)]),
    (stats.probability_of_improvement, [(6, 4), (5, 4)]), (stats.iqm, [(5, 5)]), (stats.iqm, [(7, 3)]),
    (stats.mean, [(5, 1)]), (stats.mean, [(10, 1)]), (stats.mean, [(5, 3)]),
])
@pytest.mark.parametrize("chunk_cells", [stats.CHUNK_CELLS, 100])  # all resamples in one step, or 2,000 / 100 of them
def test_bootstrap_ci_is_rliables_interval_of_the_same_resamples(statistic, shapes, chunk_cells, monkeypatch):
    # The intervals are vectorised, not rliable's calls: they must be rliable's numbers, equal or unequal runs,
    # however many resamples a step takes.
    monkeypatch.setattr(stats, "CHUNK_CELLS", chunk_cells)
    generator = np.random.default_rng(1)
    scores = [generator.normal(size=shape) + 0.3 * index for index, shape in enumerate(shapes)]
    scores[0][0, 0] = scores[-1][0, 0]  # a tie, which counts half
    assert stats.bootstrap_ci(statistic, *scores) == tuple(rliables_interval(statistic, *scores))  # to the last digit


def test_resampled_draws_rliables_resamples_under_each_seed():
    # The edge check redraws a bound under other seeds: under a seed it must give rliable's own interval.
    generator = np.random.default_rng(1)
    x, y = generator.normal(size=(5, 3)), generator.normal(size=(5, 3)) + 0.3
    outside = np.random.get_state()
    assert (stats.redrawn_bounds("probability_of_improvement", x, y, seeds=range(7, 8))[0] ==
            rliables_interval(stats.probability_of_improvement, x, y, seed=7)).all()
    assert (np.random.get_state()[1] == outside[1]).all()  # the caller's generator is left as it was


def test_bootstrap_ci_refuses_a_statistic_it_has_no_vectorised_form_of_and_scores_of_another_shape():
    for statistic in (np.median, np.mean):  # np.mean: another function of a name it has
        with pytest.raises(ValueError, match="no vectorised form of <function .*; it has probability_of_improvement, iqm"):
            stats.bootstrap_ci(statistic, np.ones((5, 1)))
    with pytest.raises(ValueError, match=r"scores are \(runs x tasks\) arrays, got shapes \[\(5, 3, 3\)\]"):
        stats.bootstrap_ci(stats.mean, np.ones((5, 3, 3)))


@pytest.mark.parametrize("below, side, crosses", [
    (50, "low", True),  # 2.5% of the resamples at or below the threshold: the lower bound is at it
    (30, "low", True),  # 1.5%: within 5 binomial sds (0.0175 of the share) of 2.5%
    (0, "low", False),  # none: the lower bound stays above under any seed
    (400, "low", False),  # 20%: it stays below
    (1950, "high", True),  # 97.5% below the threshold: the upper bound is at it
    (2000, "high", False),  # all below: it stays below
])
def test_a_bound_may_cross_its_threshold_only_within_its_bootstraps_noise(below, side, crosses):
    values = np.r_[np.full(below, 0.4), np.full(2000 - below, 0.6)]
    assert stats.may_cross(values, side, 0.5) is crosses
