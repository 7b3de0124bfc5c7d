"""Wall time of `terl reproduce` (10 seeds) and where it goes.

    python benchmarks/reproduce.py            # every experiment, a table
    python benchmarks/reproduce.py --only same,similar,different,six-tasks,interleaved
    python benchmarks/reproduce.py --json     # one JSON object

Runs the full reproduction into a temporary directory (nothing is reused) and
prints the total wall time, the report's share, and per experiment the lane
seconds (summed over its lanes; all lanes share one pool, so the
per-experiment wall share is lane seconds / workers).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--seeds", default="10")
    parser.add_argument("--only", help="comma-separated experiments [default: all]")
    args = parser.parse_args()
    only = ["--only", args.only] if args.only else []
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "terl.cli",
                "reproduce",
                "--no-progress",
                "--seeds",
                args.seeds,
                *only,
                "--out",
                out,
                "--results-md",
                str(Path(out) / "results.md"),
            ],
            check=True,
            capture_output=True,
        )
        total = time.perf_counter() - start
        experiments, workers = {}, 1
        for run in sorted(Path(out).glob("*/run.json")):
            meta = json.loads(run.read_text())
            experiments[run.parent.name] = round(sum(meta["lane_seconds"].values()), 1)
            workers = meta["workers"]
        report = (Path(out) / "report" / "report.md").stat().st_mtime - max(
            p.stat().st_mtime for p in Path(out).glob("*/lanes/*.parquet")
        )
    result = {
        "reproduce_s": round(total, 1),
        "workers": workers,
        "report_s": round(report, 1),
        "lane_seconds": experiments,
    }
    if args.json:
        print(json.dumps(result))
        return
    print(
        f"terl reproduce: {total:.1f} s wall on {workers} workers "
        f"(report and figures: {report:.1f} s)"
    )
    for name, seconds in experiments.items():
        print(f"  {name:>12}: {seconds:7.1f} lane-seconds  (~{seconds / workers:5.1f} s wall)")


if __name__ == "__main__":
    main()
