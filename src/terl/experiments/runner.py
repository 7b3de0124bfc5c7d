"""Run every lane (models x seeds) of one or several configs, in parallel, resumably.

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
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, \
    TimeElapsedColumn, TimeRemainingColumn

from ..config import Config
from ..engine.plants import PLANTS
from .lane import NumericalError, lane_trial_count, run_lane_with_agent
from .store import agent_path, lane_path, load_results, now, prepare_run_dir, \
    previous_lane_seconds, write_agent, write_lane, write_metadata


class LaneErrors(RuntimeError):
    """Some lanes failed; finished lanes are saved.  ``errors`` lists the messages."""

    def __init__(self, errors: list[str]):
        super().__init__("; ".join(errors))
        self.errors = errors


_progress_queue = None


def _init_worker(progress_queue):
    global _progress_queue
    _progress_queue = progress_queue


def _run_and_store(config: Config, model: str, seed: int, out_dir: Path | None, report):
    """Run one lane, write its file if ``out_dir``; return (table or None, seconds)."""
    start = time.perf_counter()
    table, agent = run_lane_with_agent(config, model, seed, progress=report)
    if out_dir is not None:
        write_agent(agent, agent_path(out_dir, model, seed))  # before the lane file: a
        write_lane(table, lane_path(out_dir, model, seed))   # finished lane has both
        table = None
    return table, time.perf_counter() - start


def _lane_job(config_dict: dict, model: str, seed: int, out_dir: str | None):
    """Worker entry point."""
    report = (lambda n: _progress_queue.put(n)) if _progress_queue is not None else None
    return _run_and_store(Config.from_dict(config_dict), model, seed,
                          Path(out_dir) if out_dir is not None else None, report)


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@dataclass
class _Job:
    """One config's lanes and its bookkeeping."""

    config: Config
    run_dir: Path | None
    todo: list = field(default_factory=list)
    done: list = field(default_factory=list)
    seconds: dict = field(default_factory=dict)
    tables: dict = field(default_factory=dict)
    errors: list = field(default_factory=list)
    started: str = ""

    def save_metadata(self, workers, finished=None):
        if self.run_dir is not None:
            write_metadata(self.run_dir, self.config, self.started, finished, self.done,
                           self.errors, workers, self.seconds)


def run_experiment(config: Config, out_dir: str | Path | None = None, workers: int | None = None,
                   progress: bool = True, allow_code_change: bool = False) -> pa.Table:
    """Run all lanes of ``config``; return the per-trial table of every lane.

    With ``out_dir`` the run is stored there (and resumed if it already holds
    finished lanes of the same config); without, nothing is written.
    ``workers`` defaults to the number of cores.  Resuming a run started by a
    different package source is refused unless ``allow_code_change``.
    """
    return run_many([(config, out_dir)], workers, progress,
                    allow_code_change=allow_code_change)[0]


def run_many(runs, workers: int | None = None, progress: bool = True,
             label: str | None = None, allow_code_change: bool = False) -> list[pa.Table]:
    """Run several ``(config, out_dir)`` pairs through one pool and one progress bar."""
    for config, _ in runs:  # before any work: what the config alone cannot check
        PLANTS[config.experiment.plant].validate(config)
    jobs = []
    for config, out_dir in runs:
        job = _Job(config, Path(out_dir) if out_dir is not None else None, started=now())
        lanes = [(m, s) for m in config.experiment.models for s in config.experiment.seeds]
        if job.run_dir is not None:
            prepare_run_dir(job.run_dir, config, allow_code_change)
            job.done = [f"{m}__seed{s}" for m, s in lanes if lane_path(job.run_dir, m, s).exists()]
            job.seconds = {k: v for k, v in previous_lane_seconds(job.run_dir).items()
                           if k in job.done}
        job.todo = [(m, s) for m, s in lanes if f"{m}__seed{s}" not in job.done]
        jobs.append(job)
    n_todo = sum(len(j.todo) for j in jobs)
    workers = max(1, min(workers or default_workers(), n_todo or 1))
    for job in jobs:
        job.save_metadata(workers)
    if label is None:
        label = f"{jobs[0].config.experiment.name} [{jobs[0].config.preset}]" if len(jobs) == 1 \
            else f"{len(jobs)} experiments"
    total = sum(lane_trial_count(j.config) * len(j.todo) for j in jobs)
    with Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TextColumn("trials"),
                  TimeElapsedColumn(), TimeRemainingColumn(), disable=not progress) as bar:
        task = bar.add_task("trials", total=total)

        def finished(job, model, seed, result):
            table, seconds = result
            key = f"{model}__seed{seed}"
            job.done.append(key)
            job.seconds[key] = round(seconds, 3)
            if table is not None:
                job.tables[(model, seed)] = table
            job.save_metadata(workers)

        if workers == 1:
            for job in jobs:
                for model, seed in job.todo:
                    try:
                        result = _run_and_store(job.config, model, seed, job.run_dir,
                                                lambda n: bar.advance(task, n))
                    except NumericalError as err:
                        job.errors.append(str(err))
                        continue
                    finished(job, model, seed, result)
        else:
            _run_pool(jobs, workers, bar, task, finished)
    for job in jobs:
        job.save_metadata(workers, finished=now())
    errors = [e for job in jobs for e in job.errors]
    if errors:
        raise LaneErrors(errors)
    return [load_results(j.run_dir) if j.run_dir is not None
            else pa.concat_tables([j.tables[lane] for lane in j.todo]) for j in jobs]


def _run_pool(jobs, workers, bar, task, finished):
    ctx = mp.get_context("spawn")
    progress_queue = ctx.Queue()

    def drain():
        while True:
            try:
                bar.advance(task, progress_queue.get_nowait())
            except queue_module.Empty:
                return

    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(progress_queue,)) as pool:
        futures = {}
        for job in jobs:
            config_dict = job.config.to_dict()
            out = str(job.run_dir) if job.run_dir is not None else None
            for model, seed in job.todo:
                futures[pool.submit(_lane_job, config_dict, model, seed, out)] = (job, model, seed)
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                drain()
                for future in done:
                    job, model, seed = futures[future]
                    try:
                        result = future.result()
                    except NumericalError as err:
                        job.errors.append(str(err))
                        continue
                    finished(job, model, seed, result)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    drain()
