"""The one statistics module against hand-computed values (terl.analysis.stats)."""

import numpy as np
import pytest
from scipy import stats as scipy_stats

from terl.analysis import stats as S


def test_t_interval_by_hand():
    # 1..5: mean 3, sd sqrt(2.5), t_{0.975, 4} = 2.776445
    mean, half = S.t_interval([1, 2, 3, 4, 5])
    assert mean == 3.0
    assert half == pytest.approx(2.776445105 * np.sqrt(2.5) / np.sqrt(5), rel=1e-8)
    assert np.isnan(S.t_interval([7.0])[1])


def test_t_band_is_the_t_interval_per_column():
    per_seed = np.array([[1.0, 10.0], [2.0, 10.0], [3.0, 13.0], [4.0, 11.0], [5.0, 10.0]])
    mean, half = S.t_band(per_seed)
    for j in range(2):
        m, h = S.t_interval(per_seed[:, j])
        assert mean[j] == pytest.approx(m) and half[j] == pytest.approx(h)
    assert S.t_band(per_seed[:1])[1] is None


def test_welch_and_paired_are_the_papers_tests():
    a, b = [1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0, 9.0]
    # Welch by hand: t = (m_a - m_b) / sqrt(s_a^2/n + s_b^2/n)
    t_hand = (2.5 - 5.25) / np.sqrt(np.var(a, ddof=1) / 4 + np.var(b, ddof=1) / 4)
    assert S.welch(a, b)[0] == pytest.approx(t_hand)
    # paired by hand: t = mean(d) / (sd(d) / sqrt(n)), d = after - before
    d = np.subtract(b, a)
    assert S.paired(b, a)[0] == pytest.approx(d.mean() / (d.std(ddof=1) / 2.0))


def test_bootstrap_interval_is_bca_and_fixed():
    values = np.array([3.0, 5.0, 4.0, 9.0, 4.5, 6.0, 5.5, 2.0, 7.0, 4.0])
    mean, low, high = S.bootstrap_interval(values)
    assert mean == pytest.approx(values.mean())
    assert low < mean < high
    reference = scipy_stats.bootstrap(
        (values,),
        np.mean,
        n_resamples=S.BOOTSTRAP_RESAMPLES,
        method="BCa",
        rng=np.random.default_rng(S.BOOTSTRAP_SEED),
    )
    assert (low, high) == (reference.confidence_interval.low, reference.confidence_interval.high)
    assert S.bootstrap_interval(values) == (mean, low, high)  # the same each time
    assert S.bootstrap_interval([2.0, 2.0, 2.0]) == (2.0, 2.0, 2.0)


def test_bootstrap_interval_covers_the_true_mean_about_95_percent():
    rng = np.random.default_rng(0)
    hits = sum(
        low <= 3.0 <= high
        for low, high in (
            S.bootstrap_interval(rng.normal(3.0, 2.0, size=30), resamples=1000)[1:]
            for _ in range(200)
        )
    )
    assert 0.88 <= hits / 200 <= 0.99


def test_iqm_by_hand():
    # the middle half of 1..8 is 3, 4, 5, 6
    assert S.iqm(np.arange(1, 9)) == pytest.approx(4.5)
    # one outlier does not move the IQM: rows are runs, columns tasks
    scores = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 1000.0]])
    assert S.iqm(scores) == pytest.approx(np.mean([3.0, 4.0, 5.0, 6.0]))


def test_iqm_interval_is_stratified_and_reproducible():
    rng = np.random.default_rng(3)
    scores = np.column_stack([rng.normal(0, 1, 12), rng.normal(100, 1, 12)])
    point, low, high = S.iqm_interval(scores)
    assert low < point < high
    # stratified: every resample keeps 12 runs of each task, so the IQM stays between the
    # two task clusters' centres; an unstratified resample of all 24 values would not
    assert 30 < low and high < 70
    state = np.random.get_state()[1].copy()
    assert S.iqm_interval(scores) == (point, low, high)
    assert np.array_equal(np.random.get_state()[1], state)  # the global generator is untouched


def rliables_interval(score_dict, func, reps, **kwargs):
    """rliable's own ``get_interval_estimates`` as the package called it before D87: the
    global generator seeded with BOOTSTRAP_SEED (rliable 1.2 draws from it), restored after."""
    import warnings

    from rliable import library

    saved = np.random.get_state()
    np.random.seed(S.BOOTSTRAP_SEED)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            if "taus" in kwargs:
                return library.create_performance_profile(
                    score_dict, kwargs["taus"], reps=reps, confidence_interval_size=0.95
                )
            return library.get_interval_estimates(
                score_dict, func, reps=reps, random_state=np.random.RandomState(S.BOOTSTRAP_SEED)
            )
    finally:
        np.random.set_state(saved)


#: score matrices (runs, tasks): normal, integer (many ties) and rounded exponential scores
def score_cases(rng):
    for runs, tasks in [(2, 1), (3, 2), (7, 3), (10, 6), (13, 1)]:
        yield rng.normal(100, 30, (runs, tasks))
        yield rng.integers(50, 60, (runs, tasks)).astype(float)
        yield np.round(rng.exponential(50, (runs, tasks)))


def test_iqm_and_its_interval_are_rliables_to_the_bit():
    # the IQM is computed without scipy's per-call overhead and its bootstrap vectorised
    # (D87): both must stay rliable's, bit for bit, ties, integers and nan included
    from rliable import metrics

    rng = np.random.default_rng(11)
    for runs, tasks in [(1, 1), (3, 1), (4, 4), (7, 3), (10, 6), (13, 2)]:
        for scores in (
            rng.normal(0, 1, (runs, tasks)),
            rng.integers(0, 5, (runs, tasks)).astype(float),  # many ties
        ):
            assert S.iqm(scores) == metrics.aggregate_iqm(scores)
    assert np.isnan(S.iqm(np.array([[1.0, np.nan, 3.0, 4.0]])))
    for scores in score_cases(rng):
        point, interval = rliables_interval(
            {"x": scores}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=300
        )
        ours = S.iqm_interval(scores, resamples=300)
        assert ours == (point["x"][0], interval["x"][0, 0], interval["x"][1, 0]), scores.shape


def test_the_improvement_interval_is_rliables_to_the_bit():
    # rliable's StratifiedIndependentBootstrap around the pair count of one resample (the
    # statistic test_probability_of_improvement_is_rliables checks against rliable's own)
    def pair_count(x, y):
        greater = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
        ties = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
        return float(np.mean(greater + ties / 2))

    rng = np.random.default_rng(12)
    for x in score_cases(rng):
        y = np.round(rng.normal(100, 30, (rng.integers(2, 9), x.shape[1])))  # other run counts
        _, interval = rliables_interval({"xy": (-x, -y)}, pair_count, reps=300)
        point, low, high = S.probability_of_improvement(x, y, resamples=300)
        assert (point, low, high) == (pair_count(-x, -y), *np.ravel(interval["xy"]))


def test_the_performance_profile_is_rliables_to_the_bit():
    rng = np.random.default_rng(13)
    for scores in score_cases(rng):
        taus = np.linspace(scores.min(), scores.max(), 12)
        profile, interval = rliables_interval({"x": -scores}, None, reps=200, taus=-taus)
        fraction, low, high = S.performance_profile(scores, taus, resamples=200)
        assert np.array_equal(fraction, profile["x"])
        assert np.array_equal(low, interval["x"][0]) and np.array_equal(high, interval["x"][1])


def test_probability_of_improvement_by_hand():
    # lower is better: pairs (x, y) with x < y are 6 of 9, ties 2 of 9 -> (6 + 1) / 9
    x, y = np.array([1.0, 2.0, 3.0]), np.array([2.0, 3.0, 4.0])
    assert S.probability_of_improvement(x, y)[0] == pytest.approx(7 / 9)
    assert S.probability_of_improvement(x, y, lower_is_better=False)[0] == pytest.approx(2 / 9)
    assert S.probability_of_improvement(x, x)[0] == pytest.approx(0.5)


def test_probability_of_improvement_is_rliables():
    from rliable import metrics

    rng = np.random.default_rng(5)
    x, y = rng.normal(0, 1, (10, 3)), rng.normal(0.4, 1, (10, 3))
    point, low, high = S.probability_of_improvement(x, y, lower_is_better=False)
    assert point == pytest.approx(metrics.probability_of_improvement(x, y))
    assert low < point < high


def test_bad_score_matrices_are_refused():
    with pytest.raises(ValueError, match="tasks"):
        S.probability_of_improvement(np.ones((3, 2)), np.ones((3, 1)))
    with pytest.raises(ValueError, match="runs, tasks"):
        S.iqm(np.ones((2, 2, 2)))


def test_performance_profile_by_hand():
    # 6 scores (3 runs x 2 tasks); lower is better: the fraction below each tau
    scores = np.array([[100.0, 300.0], [200.0, 400.0], [50.0, 500.0]])
    fraction, low, high = S.performance_profile(scores, [60, 250, 450, 600])
    np.testing.assert_allclose(fraction, [1 / 6, 3 / 6, 5 / 6, 1.0])
    assert np.all(low <= fraction) and np.all(fraction <= high)
    higher, _, _ = S.performance_profile(scores, [60, 250], lower_is_better=False)
    np.testing.assert_allclose(higher, [5 / 6, 3 / 6])
    again = S.performance_profile(scores, [60, 250, 450, 600])
    assert all(np.array_equal(a, b) for a, b in zip(again, (fraction, low, high)))
