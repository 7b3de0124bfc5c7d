"""Cost of the sweep statistics (terl.analysis.stats), which dominate a small sweep's
summary: one call each on a (10 seeds, 6 tasks) score matrix, at the package's resamples.

    python benchmarks/stats.py [--json]

* ``iqm_interval_s``: the IQM with its stratified-bootstrap interval (2000 resamples,
  vectorised, D87);
* ``rliable_iqm_interval_s``: the same interval from rliable itself (its bootstrap, with
  ``aggregate_iqm``, ``scipy.stats.trim_mean``, as the statistic), as terl computed it
  before; the two intervals must be equal to the bit, and the script fails if they are not
  (rliable is in the test extra);
* ``probability_of_improvement_s`` and ``performance_profile_s`` (20 thresholds).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from terl.analysis import stats as S


def seconds(call) -> tuple[float, object]:
    start = time.perf_counter()
    value = call()
    return time.perf_counter() - start, value


def rliable_iqm_interval(scores):
    """rliable's own interval: its stratified bootstrap with its ``aggregate_iqm``, the
    global generator seeded as terl seeded it before D87 (rliable 1.2 draws from it)."""
    import warnings

    from rliable import library, metrics

    saved = np.random.get_state()
    np.random.seed(S.BOOTSTRAP_SEED)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            point, interval = library.get_interval_estimates(
                {"x": scores},
                lambda x: np.array([metrics.aggregate_iqm(x)]),
                reps=S.BOOTSTRAP_RESAMPLES,
                random_state=np.random.RandomState(S.BOOTSTRAP_SEED),
            )
    finally:
        np.random.set_state(saved)
    return point["x"][0], interval["x"][0, 0], interval["x"][1, 0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    x, y = rng.normal(100, 20, (10, 6)), rng.normal(110, 20, (10, 6))
    rliable_iqm_interval(x[:3])  # import rliable and arch once
    out = {}
    out["iqm_interval_s"], ours = seconds(lambda: S.iqm_interval(x))
    out["rliable_iqm_interval_s"], theirs = seconds(lambda: rliable_iqm_interval(x))
    if ours != tuple(map(float, theirs)):
        raise SystemExit(f"the IQM intervals differ: terl {ours}, rliable {theirs}")
    out["probability_of_improvement_s"], _ = seconds(lambda: S.probability_of_improvement(x, y))
    taus = np.linspace(x.min(), x.max(), 20)
    out["performance_profile_s"], _ = seconds(lambda: S.performance_profile(x, taus))
    out = {key: round(value, 3) for key, value in out.items()}
    if args.json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            print(f"{key:>30}: {value}")


if __name__ == "__main__":
    main()
