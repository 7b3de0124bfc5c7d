"""Throughput of the compiled engine: environment + TERL lane-steps per second.

    python benchmarks/throughput.py            # a table
    python benchmarks/throughput.py --json     # one JSON object

Measures, for E = 10 and E = 30 experts (D = 441 features, J = 2 joints),
TERL learning on task C (the default `similar` test's first task):

* ``E*_one_lane``: one lane on one core (warm, compilation cached);
* ``E*_all_cores``: one lane per core, all cores at once (sum of lanes);

and ``default_job_s``, the wall time of the README's default job
(`terl run similar`, 10 seeds x 4 models, including start-up); with ``--reproduce`` also
``reproduce_2d_s``, the wall time of `terl reproduce --only
same,similar,different,six-tasks,interleaved` (10 seeds, report and figures included,
into a fresh directory).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import subprocess
import sys
import tempfile
import time

import numpy as np

TRIALS = 120


def lane_steps_per_second(n_experts: int, seed: int = 0) -> float:
    from terl import make_config
    from terl.experiments.lane import Lane

    cfg = make_config(
        "similar", seeds=[seed], models=["TERL"], overrides=[f"agent.n_experts={n_experts}"]
    )
    lane = Lane(cfg, "TERL", seed)
    lane.trials(np.zeros(3, np.int64), True)  # warm-up: load the cached compiled code
    start = time.perf_counter()
    out = lane.trials(np.zeros(TRIALS, np.int64), True)
    return out["steps"].sum() / (time.perf_counter() - start)


def all_cores(n_experts: int, workers: int) -> float:
    with mp.get_context("spawn").Pool(workers) as pool:
        return float(
            sum(pool.starmap(lane_steps_per_second, [(n_experts, s) for s in range(workers)]))
        )


def default_job_seconds() -> float:
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "terl.cli", "run", "similar", "--no-progress", "--out", out],
            check=True,
            capture_output=True,
        )
        return time.perf_counter() - start


TWO_D = "same,similar,different,six-tasks,interleaved"


def reproduce_2d_seconds() -> float:
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "terl.cli",
                "reproduce",
                "--only",
                TWO_D,
                "--no-progress",
                "--out",
                out,
            ],
            check=True,
            capture_output=True,
        )
        return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=3, help="best of N for the lane rates")
    parser.add_argument(
        "--reproduce",
        action="store_true",
        help="also time the 2D reproduction (reproduce_2d_s, ~2 min)",
    )
    args = parser.parse_args()
    from terl.experiments.runner import default_workers

    workers = default_workers()
    lane_steps_per_second(10)  # make sure the compilation cache exists
    result = {}
    for E in (10, 30):
        result[f"E{E}_one_lane"] = max(lane_steps_per_second(E) for _ in range(args.repeats))
        result[f"E{E}_all_cores"] = max(all_cores(E, workers) for _ in range(args.repeats))
    result["default_job_s"] = default_job_seconds()
    if args.reproduce:
        result["reproduce_2d_s"] = reproduce_2d_seconds()
    if args.json:
        print(json.dumps(result))
        return
    print(f"cores: {workers}")
    for key, value in result.items():
        if key.endswith("_s"):
            print(f"{key:>16}: {value:8.1f} s")
        else:
            print(
                f"{key:>16}: {value / 1e3:8.0f} k lane-steps/s  ({1e6 / value * (workers if 'all' in key else 1):.2f} us/step per core)"
            )


if __name__ == "__main__":
    main()
