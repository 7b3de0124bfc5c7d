"""Every interval and test of the package, in one place and under one policy.

* **The paper's tables** (summary tables, Table 1, the claims, figure bands): the mean
  over seeds with a Student t 95% interval (:func:`t_interval`, :func:`t_band`), Welch's
  t-test for learning speed (:func:`welch`), the paired t-test for forgetting
  (:func:`paired`), all from ``scipy.stats``.
* **Metrics without a normality assumption** (docs/spec.md §6 transfer metrics, the ablation,
  Fig. 9, the iCub table): the mean with a BCa bootstrap 95% interval
  (``scipy.stats.bootstrap``; :func:`bootstrap_interval`).
* **Aggregates across tasks and variants** (``terl sweep``): the interquartile mean with
  a stratified-bootstrap 95% interval (:func:`iqm_interval`), the probability of
  improvement (:func:`probability_of_improvement`) and performance profiles
  (:func:`performance_profile`), as ``rliable`` 1.2 (Agarwal et al., NeurIPS 2021)
  computes them, bit for bit, but over all resamples at once (D87; ``tests/test_stats.py``
  checks them against rliable).  Score matrices are (runs, tasks): runs are seeds, tasks
  the strata.

Every bootstrap uses a fixed seed (:data:`BOOTSTRAP_SEED`), so a report is the same
each time it is drawn; none touches NumPy's global generator.  Reaching times and forgetting are lower-is-better; the
probability of improvement is oriented accordingly (``lower_is_better``).
"""

from __future__ import annotations

import numpy as np
from scipy import stats as _scipy

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
PROFILE_RESAMPLES = 1000  #: per threshold of a performance profile (each resample scores all)


def t_interval(values, level: float = CONFIDENCE) -> tuple[float, float]:
    """Mean over seeds and the half-width of its Student t interval (nan if n < 2)."""
    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        return (float(values.mean()) if len(values) else float("nan")), float("nan")
    half = _scipy.t.ppf(0.5 + level / 2, len(values) - 1) * _scipy.sem(values)
    return float(values.mean()), float(half)


def t_band(per_seed, level: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray | None]:
    """Mean over seeds (rows) and the half-width of its t interval per column (None if
    fewer than two seeds): the band of a learning curve."""
    per_seed = np.asarray(per_seed, dtype=float)
    n = per_seed.shape[0]
    mean = per_seed.mean(axis=0)
    if n < 2:
        return mean, None
    return mean, _scipy.t.ppf(0.5 + level / 2, n - 1) * _scipy.sem(per_seed, axis=0)


def welch(a, b) -> tuple[float, float]:
    """Welch's t-test of two independent samples: (t, two-sided p)."""
    t, p = _scipy.ttest_ind(np.asarray(a, float), np.asarray(b, float), equal_var=False)
    return float(t), float(p)


def paired(after, before) -> tuple[float, float]:
    """Paired t-test of ``after`` against ``before`` (same seeds): (t, two-sided p)."""
    t, p = _scipy.ttest_rel(np.asarray(after, float), np.asarray(before, float))
    return float(t), float(p)


def bootstrap_interval(
    values, level: float = CONFIDENCE, resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float, float]:
    """(mean, low, high): the mean over seeds with its BCa bootstrap interval.

    Identical values give a zero-width interval; a single value no interval (nan)."""
    values = np.asarray(values, dtype=float)
    if len(values) == 0:
        return float("nan"), float("nan"), float("nan")
    mean = float(values.mean())
    if len(values) < 2:
        return mean, float("nan"), float("nan")
    if np.ptp(values) == 0:
        return mean, mean, mean
    result = _scipy.bootstrap(
        (values,),
        np.mean,
        n_resamples=resamples,
        confidence_level=level,
        method="BCa",
        rng=np.random.default_rng(BOOTSTRAP_SEED),
    )
    return mean, float(result.confidence_interval.low), float(result.confidence_interval.high)


def _score_matrix(scores) -> np.ndarray:
    scores = np.asarray(scores, dtype=float)
    if scores.ndim == 1:
        scores = scores[:, None]
    if scores.ndim != 2 or scores.shape[0] < 1 or scores.shape[1] < 1:
        raise ValueError(f"scores of shape {scores.shape} are not allowed: give (runs, tasks)")
    return scores


def _run_indices(n_runs: int, n_tasks: int, reps: int, state) -> np.ndarray:
    """(reps, runs, tasks) run indices: rliable 1.2's ``StratifiedBootstrap.update_indices``
    (``np.random.choice(runs, (runs, tasks))`` per resample, each task a stratum), all
    resamples in one draw (the same stream: MT19937's legacy ``choice``)."""
    return state.choice(n_runs, (reps, n_runs, n_tasks), replace=True)


def _resampled(scores: np.ndarray, runs: np.ndarray) -> np.ndarray:
    """(reps, runs, tasks): ``scores[runs[r, i, j], j]``, rliable's resampled matrices."""
    return scores[runs, np.arange(scores.shape[1])]


def _percentile_interval(results: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) per column of the (reps, k) bootstrap estimates: arch 7's
    ``conf_int(method="percentile")``, the same percentiles column by column."""
    alpha = (1.0 - level) / 2
    bounds = [100 * alpha, 100 * (1.0 - alpha)]
    low, high = np.zeros(results.shape[1]), np.zeros(results.shape[1])
    for i in range(results.shape[1]):
        low[i], high[i] = np.percentile(results[:, i], bounds)
    return low, high


def _iqm_rows(flat: np.ndarray) -> np.ndarray:
    """rliable's ``aggregate_iqm`` (``scipy.stats.trim_mean(x, 0.25, axis=None)``) of every
    row of a (reps, n) array, computed as ``trim_mean`` computes it (the same partition,
    slice and mean, so the same bits) without scipy's per-call argument handling, and
    ``nan`` for a row with a nan (``nan_policy="propagate"``)."""
    low = int(0.25 * flat.shape[1])
    high = flat.shape[1] - low
    out = np.mean(np.partition(flat, (low, high - 1), axis=1)[:, low:high], axis=1)
    out[np.isnan(flat).any(axis=1)] = np.nan
    return out


def _aggregate_iqm(scores: np.ndarray) -> float:
    """:func:`_iqm_rows` of one score matrix, all its scores as one row."""
    return float(_iqm_rows(np.ravel(scores).astype(float)[None])[0])


def iqm(scores) -> float:
    """The interquartile mean of every (run, task) score (rliable's ``aggregate_iqm``)."""
    return _aggregate_iqm(_score_matrix(scores))


def iqm_interval(
    scores, level: float = CONFIDENCE, resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float, float]:
    """(IQM, low, high): the IQM of a (runs, tasks) score matrix with rliable's
    stratified-bootstrap interval (runs resampled within each task)."""
    scores = _score_matrix(scores)
    if scores.shape[0] < 2:
        return _aggregate_iqm(scores), float("nan"), float("nan")
    state = np.random.RandomState(BOOTSTRAP_SEED)
    runs = _run_indices(*scores.shape, resamples, state)
    results = _iqm_rows(_resampled(scores, runs).reshape(resamples, -1))
    low, high = _percentile_interval(results[:, None], level)
    return _aggregate_iqm(scores), float(low[0]), float(high[0])


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 per task, averaged over tasks: rliable's
    ``probability_of_improvement`` (the Mann-Whitney U over n_x n_y), by counting pairs;
    of each resample r of (reps, runs, tasks) arrays ``x`` and ``y``."""
    greater = (x[:, :, None, :] > y[:, None, :, :]).mean(axis=(1, 2))
    ties = (x[:, :, None, :] == y[:, None, :, :]).mean(axis=(1, 2))
    return np.mean(greater + ties / 2, axis=1)


def probability_of_improvement(
    x,
    y,
    lower_is_better: bool = True,
    level: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> tuple[float, float, float]:
    """(P, low, high): the probability that a run of X beats a run of Y on a task, averaged
    over tasks, with rliable's stratified-bootstrap interval.  ``x`` and ``y`` are
    (runs, tasks) score matrices with the same tasks."""
    x, y = _score_matrix(x), _score_matrix(y)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x has {x.shape[1]} tasks, y {y.shape[1]}: they must be the same")
    if lower_is_better:
        x, y = -x, -y
    point = float(_improvement(x[None], y[None])[0])
    if min(x.shape[0], y.shape[0]) < 2:
        return point, float("nan"), float("nan")
    # rliable's StratifiedIndependentBootstrap: per resample x's indices, then y's
    # (choice(n, size) with replacement is randint(0, n, size): the same draws, less overhead)
    state = np.random.RandomState(BOOTSTRAP_SEED)
    runs_x, runs_y = np.empty((resamples, *x.shape), int), np.empty((resamples, *y.shape), int)
    for r in range(resamples):
        runs_x[r] = state.randint(0, x.shape[0], x.shape)
        runs_y[r] = state.randint(0, y.shape[0], y.shape)
    results = _improvement(_resampled(x, runs_x), _resampled(y, runs_y))
    low, high = _percentile_interval(results[:, None], level)
    return point, float(low[0]), float(high[0])


def performance_profile(
    scores,
    taus,
    lower_is_better: bool = True,
    level: float = CONFIDENCE,
    resamples: int = PROFILE_RESAMPLES,
):
    """rliable's performance profile (score distribution) of a (runs, tasks) score matrix:
    per threshold tau, the fraction of (run, task) scores better than tau (lower is
    better: below tau), with its stratified-bootstrap interval.  Returns (fraction, low,
    high), arrays over ``taus``."""
    scores, taus = _score_matrix(scores), np.asarray(taus, dtype=float)
    if lower_is_better:
        scores, taus = -scores, -taus
    state = np.random.RandomState(BOOTSTRAP_SEED)
    runs = _run_indices(*scores.shape, resamples, state)
    flat = _resampled(scores, runs).reshape(resamples, -1)
    results = np.empty((resamples, taus.size))
    block = max(1, 20_000_000 // max(1, flat.shape[1] * taus.size))  # bounded memory
    for r in range(0, resamples, block):
        results[r : r + block] = _fractions_above(flat[r : r + block], taus)
    low, high = _percentile_interval(results, level)
    return _fractions_above(np.ravel(scores)[None], taus)[0], low, high


def _fractions_above(flat: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """(rows, taus): per row of scores, the fraction above each tau (rliable's
    ``score_distributions``, ``np.mean(scores > tau)``)."""
    return (flat[:, :, None] > taus).mean(axis=1)
