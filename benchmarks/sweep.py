"""Executor costs of `terl sweep`: Ray's start-up, the per-lane overhead of each executor,
and (``--full``) the wall time of a 9-variant x 10-seed sweep with each executor.

    python benchmarks/sweep.py [--full] [--json] [--workers N]

* ``ray_init_s``: ``ray.init(num_cpus=N)`` of a local instance (and ``ray_shutdown_s``);
* per executor, from two sweeps of tiny lanes (40 and 160 lanes of one trial each, on a
  warm Numba cache): ``lane_overhead_ms``, the slope (extra wall time per extra lane
  beyond running it in-process, divided over the workers), and ``startup_s``, the
  intercept (pool start or ``ray.init`` + worker start, the summary of a sweep included);
* ``sweep_9x10_s`` (``--full``): `terl sweep similar --grid agent.zeta=3,6,12 --grid
  agent.n_experts=5,10,30 --seeds 10 --models TERL,EXP` per executor (180 lanes), summary
  included, each into a fresh directory.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from terl.experiments.lane import run_lane
from terl.experiments.runner import default_workers
from terl.studies.sweep import make_sweep, run_sweeps

TINY = dict(
    models=("EXP", "TERL"),
    trials_per_task=1,
    overrides=("experiment.forgetting_trials=1", "arm.timeout=50"),
)
FULL_GRID = ("agent.zeta=3,6,12", "agent.n_experts=5,10,30")


def tiny_sweep(seeds: int):
    """2 variants x 2 models x ``seeds`` lanes of one trial per task."""
    return make_sweep("similar", grid=("agent.zeta=3,6",), seeds=tuple(range(seeds)), **TINY)


def in_process_seconds(sweep) -> float:
    start = time.perf_counter()
    for config in sweep.configs().values():
        for model in config.experiment.models:
            for seed in config.experiment.seeds:
                run_lane(config, model, seed)
    return time.perf_counter() - start


def sweep_seconds(sweep, executor: str, workers: int, root: Path, name: str) -> float:
    start = time.perf_counter()
    run_sweeps([(sweep, root / name)], workers=workers, progress=False, executor=executor)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="also the 9 x 10 sweep")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--workers", type=int, default=default_workers())
    args = parser.parse_args()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    out: dict = {"workers": args.workers}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        small, large = tiny_sweep(10), tiny_sweep(40)
        in_process_seconds(small)  # compile / load the cache once
        base = {n: in_process_seconds(s) / (4 * n) for n, s in ((10, small), (40, large))}
        start = time.perf_counter()
        ray.init(num_cpus=args.workers, include_dashboard=False, logging_level="WARNING")
        out["ray_init_s"] = round(time.perf_counter() - start, 2)
        start = time.perf_counter()
        ray.shutdown()
        out["ray_shutdown_s"] = round(time.perf_counter() - start, 2)
        out["in_process_lane_ms"] = round(1000 * base[40], 2)
        out["lane_overhead_ms"], out["startup_s"] = {}, {}
        for executor in ("local", "ray"):
            walls = {
                n: sweep_seconds(s, executor, args.workers, root, f"tiny{n}-{executor}")
                for n, s in ((10, small), (40, large))
            }
            slope = (walls[40] - walls[10]) / (4 * 30)  # seconds per extra lane
            out["lane_overhead_ms"][executor] = round(1000 * (slope - base[40] / args.workers), 1)
            out["startup_s"][executor] = round(walls[10] - 40 * slope, 2)
        if args.full:
            full = make_sweep(
                "similar", grid=FULL_GRID, seeds=tuple(range(10)), models=("TERL", "EXP")
            )
            out["sweep_9x10_s"] = {
                executor: round(
                    sweep_seconds(full, executor, args.workers, root, f"full-{executor}"), 1
                )
                for executor in ("local", "ray")
            }
    if args.json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            print(f"{key:>20}: {value}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
