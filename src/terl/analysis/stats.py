"""Every interval and test of the package, in one place and under one policy.

* **The paper's tables** (summary tables, Table 1, the claims, figure bands): the mean
  over seeds with a Student t 95% interval (:func:`t_interval`, :func:`t_band`), Welch's
  t-test for learning speed (:func:`welch`), the paired t-test for forgetting
  (:func:`paired`), all from ``scipy.stats``.
* **Metrics without a normality assumption** (docs/spec.md §6 transfer metrics, the ablation,
  Fig. 9, the iCub table): the mean with a BCa bootstrap 95% interval
  (``scipy.stats.bootstrap``; :func:`bootstrap_interval`).
* **Aggregates across tasks and variants** (``terl sweep``): the interquartile mean with
  a stratified-bootstrap 95% interval (:func:`iqm_interval`) and the probability of
  improvement (:func:`probability_of_improvement`), from ``rliable`` (Agarwal et al.,
  NeurIPS 2021), and performance profiles (:func:`performance_profile`).  Score
  matrices are (runs, tasks): runs are seeds, tasks the strata.

Every bootstrap uses a fixed seed (:data:`BOOTSTRAP_SEED`), so a report is the same
each time it is drawn.  Reaching times and forgetting are lower-is-better; the
probability of improvement is oriented accordingly (``lower_is_better``).
"""

from __future__ import annotations

import contextlib
import warnings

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


def _rliable():
    from rliable import library  # imported when used: ~2 s

    return library


@contextlib.contextmanager
def _reproducible_rliable():
    """rliable, reproducibly.

    rliable 1.2 draws its stratified resamples from NumPy's *global* generator
    (``np.random.choice`` in ``StratifiedBootstrap.update_indices``) whatever
    ``random_state`` it is given, so the global generator is seeded with
    :data:`BOOTSTRAP_SEED` for the call and its previous state restored after.  The
    ``random_state`` it hands arch is deprecated there (arch 7); that warning is not the
    user's."""
    saved = np.random.get_state()
    try:
        np.random.seed(BOOTSTRAP_SEED)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            yield
    finally:
        np.random.set_state(saved)


def _stratified_bootstrap(score_dict, func, level, resamples):
    """rliable's ``get_interval_estimates`` with the fixed seed."""
    library = _rliable()
    with _reproducible_rliable():
        return library.get_interval_estimates(
            score_dict,
            func,
            reps=resamples,
            confidence_interval_size=level,
            random_state=np.random.RandomState(BOOTSTRAP_SEED),
        )


def _aggregate_iqm(scores: np.ndarray) -> float:
    """rliable's ``aggregate_iqm`` (``scipy.stats.trim_mean(scores, 0.25, axis=None)``),
    computed as ``trim_mean`` computes it (the same partition, slice and mean, so the same
    bits) without scipy's per-call argument handling: the bootstrap calls it once per
    resample, and that handling was ~95 % of a sweep summary's time."""
    flat = np.ravel(scores).astype(float, copy=False)
    if np.isnan(flat).any():  # trim_mean's nan_policy="propagate"
        return float("nan")
    low = int(0.25 * flat.size)
    high = flat.size - low
    return float(np.mean(np.partition(flat, (low, high - 1))[low:high]))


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
    point, interval = _stratified_bootstrap(
        {"x": scores}, lambda x: np.array([_aggregate_iqm(x)]), level, resamples
    )
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def _improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) + P(X = Y) / 2 per task, averaged over tasks: rliable's
    ``probability_of_improvement`` (the Mann-Whitney U over n_x n_y), by counting pairs."""
    greater = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    ties = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return float(np.mean(greater + ties / 2))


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
    point = _improvement(x, y)
    if min(x.shape[0], y.shape[0]) < 2:
        return point, float("nan"), float("nan")
    _, interval = _stratified_bootstrap({"xy": (x, y)}, _improvement, level, resamples)
    low, high = np.ravel(interval["xy"])
    return point, float(low), float(high)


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
    library = _rliable()
    with _reproducible_rliable():
        profiles, intervals = library.create_performance_profile(
            {"x": scores}, taus, reps=resamples, confidence_interval_size=level
        )
    return profiles["x"], intervals["x"][0], intervals["x"][1]
