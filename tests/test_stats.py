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
