"""Run every lane (models x seeds) of a config, in parallel, resumably.

Lanes are independent: each has its own agent and generators derived from its
seed alone (:func:`terl.experiments.lane.lane_generators`), so its results are
bit-identical whether it runs alone, in-process or beside other lanes in a
worker process.  Each lane file is written as soon as the lane finishes;
rerunning into the same directory skips finished lanes.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue as queue_module
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import pyarrow as pa
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, \
    TimeElapsedColumn, TimeRemainingColumn

from ..config import Config
from .lane import NumericalError, lane_trial_count, run_lane
from .store import load_results, lane_path, now, prepare_run_dir, write_lane, write_metadata


class LaneErrors(RuntimeError):
    """Some lanes failed; finished lanes are saved.  ``errors`` lists the messages."""

    def __init__(self, errors: list[str]):
        super().__init__("; ".join(errors))
        self.errors = errors


_progress_queue = None


def _init_worker(progress_queue):
    global _progress_queue
    _progress_queue = progress_queue


def _lane_job(config_dict: dict, model: str, seed: int, out_dir: str | None):
    """Worker entry point: run one lane and write its file."""
    config = Config.from_dict(config_dict)
    report = (lambda n: _progress_queue.put(n)) if _progress_queue is not None else None
    table = run_lane(config, model, seed, progress=report)
    if out_dir is not None:
        write_lane(table, lane_path(Path(out_dir), model, seed))
        return None
    return table


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def run_experiment(config: Config, out_dir: str | Path | None = None, workers: int | None = None,
                   progress: bool = True) -> pa.Table:
    """Run all lanes of ``config``; return the per-trial table of every lane.

    With ``out_dir`` the run is stored there (and resumed if it already holds
    finished lanes of the same config); without, nothing is written.
    ``workers`` defaults to the number of cores.
    """
    exp = config.experiment
    lanes = [(model, seed) for model in exp.models for seed in exp.seeds]
    run_dir = Path(out_dir) if out_dir is not None else None
    if run_dir is not None:
        prepare_run_dir(run_dir, config)
        lanes_done = [f"{m}__seed{s}" for m, s in lanes if lane_path(run_dir, m, s).exists()]
        todo = [(m, s) for m, s in lanes if not lane_path(run_dir, m, s).exists()]
    else:
        lanes_done, todo = [], lanes
    workers = max(1, min(workers or default_workers(), len(todo) or 1))
    started = now()
    if run_dir is not None:
        write_metadata(run_dir, config, started, None, lanes_done, [], workers)
    tables, errors = {}, []
    per_lane = lane_trial_count(config)
    with Progress(TextColumn(f"{exp.name} [{config.preset}]"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("trials"), TimeElapsedColumn(), TimeRemainingColumn(),
                  disable=not progress) as bar:
        task = bar.add_task("trials", total=per_lane * len(todo))

        def finished(model, seed, result):
            lanes_done.append(f"{model}__seed{seed}")
            if result is not None:
                tables[(model, seed)] = result
            if run_dir is not None:
                write_metadata(run_dir, config, started, None, lanes_done, errors, workers)

        if workers == 1:
            for model, seed in todo:
                try:
                    table = run_lane(config, model, seed, progress=lambda n: bar.advance(task, n))
                except NumericalError as err:
                    errors.append(str(err))
                    continue
                if run_dir is not None:
                    write_lane(table, lane_path(run_dir, model, seed))
                finished(model, seed, None if run_dir is not None else table)
        else:
            _run_pool(config, todo, run_dir, workers, bar, task, finished, errors)
    if run_dir is not None:
        write_metadata(run_dir, config, started, now(), lanes_done, errors, workers)
    if errors:
        raise LaneErrors(errors)
    if run_dir is not None:
        return load_results(run_dir)
    return pa.concat_tables([tables[lane] for lane in todo])


def _run_pool(config, todo, run_dir, workers, bar, task, finished, errors):
    ctx = mp.get_context("spawn")
    progress_queue = ctx.Queue()

    def drain():
        while True:
            try:
                bar.advance(task, progress_queue.get_nowait())
            except queue_module.Empty:
                return

    config_dict = config.to_dict()
    out = str(run_dir) if run_dir is not None else None
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(progress_queue,)) as pool:
        futures = {pool.submit(_lane_job, config_dict, m, s, out): (m, s) for m, s in todo}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                drain()
                for future in done:
                    model, seed = futures[future]
                    try:
                        result = future.result()
                    except NumericalError as err:
                        errors.append(str(err))
                        continue
                    finished(model, seed, result)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    drain()
