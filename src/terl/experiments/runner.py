"""Run every lane (models x seeds) of one or several configs, in parallel, resumably.

Lanes are independent: each has its own agent and generators derived from its seed alone
(:func:`terl.experiments.lane.lane_generators`), so its results are bit-identical
whether it runs alone, in-process, beside other lanes in a worker process or as a Ray
task on another machine. Each lane file is written as soon as the lane finishes;
rerunning into the same directory skips finished lanes, whichever executor ran them, and
a running lane keeps a checkpoint (its records and state, at most five minutes old) from
which a rerun goes on (D98). A lane that fails is reported (run directory, model, seed)
and the others go on; :class:`LaneErrors` is raised at the end. Faults (docs/faults.md):
a run directory has one writer at a time (its lock); a damaged lane file is recomputed
on resume; a disk that cannot be written stops the run (:class:`StorageError`); SIGINT
and SIGTERM stop it (:class:`Interrupted`); a config whose lanes would not fit in memory
is refused before any work (:func:`check_lane_memory`).

Executors (:data:`EXECUTORS`): ``local``, a process pool on this machine (the default,
no extra dependency), and ``ray``, one Ray task per lane (``num_cpus=1``, retried on
worker loss) on a local Ray instance or an existing cluster (``address``); Ray is the
optional extra ``terl[ray]``, imported only when chosen.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue as queue_module
import signal
import threading
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import ExitStack, contextmanager, nullcontext
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import pyarrow as pa
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from ..config import BASELINES, Config, ConfigError
from ..engine.plants import PLANTS
from ..engine.steps import agent_step_is_compiled, compile_agent_step
from .lane import Lane, check_lane_memory, lane_experts, lane_trial_count, run_lane_with_agent
from .store import (
    CorruptLaneError,
    LaneCheckpoint,
    StorageError,
    checkpoint_path,
    directory_lock,
    lane_path,
    load_results,
    now,
    prepare_run_dir,
    previous_lane_seconds,
    unchecked_lanes_warning,
    verify_lane,
    write_finished_lane,
    write_metadata,
)

EXECUTORS = ("local", "ray")
#: Ray task retries when a worker dies (a node lost, a process killed); a lane that raises
#: is not retried: it is reported.
RAY_MAX_RETRIES = 3


class ExecutorError(ConfigError):
    """An executor that cannot be used (unknown name, Ray not installed or unreachable)."""


def check_executor(executor: str, address: str | None = None) -> None:
    """Before any work: the executor exists, and Ray is installed when chosen."""
    if executor not in EXECUTORS:
        raise ExecutorError(
            f"executor {executor!r} is not allowed: choose one of {', '.join(EXECUTORS)}"
        )
    if address is not None and executor != "ray":
        raise ExecutorError(f"an address ({address!r}) is only used by the 'ray' executor")
    if executor == "ray":
        import_ray()


def import_ray():
    """The ``ray`` module, or a one-line error naming the install command."""
    try:
        import ray
    except ImportError:
        raise ExecutorError(
            "the 'ray' executor needs Ray, an optional extra: pip install 'terl[ray]'"
        ) from None
    return ray


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped a run; its finished lanes are kept.  ``exit_status``: the
    shell's 128 + signal number (130, 143)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum, self.exit_status = signum, 128 + signum


def _raise_interrupted(signum, frame):
    raise Interrupted(signum)


@contextmanager
def _on_signals(handler):
    """``handler`` for SIGINT and SIGTERM while the block runs, the previous handlers after
    it (in the main thread; elsewhere signals cannot be handled and nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, earlier in previous.items():
            signal.signal(s, earlier)


@contextmanager
def stop_on_signals():
    """SIGINT and SIGTERM raise :class:`Interrupted` while the block runs (in the main
    thread; elsewhere signals cannot be handled and nothing changes)."""
    with _on_signals(_raise_interrupted):
        yield


@contextmanager
def signals_deferred():
    """SIGINT and SIGTERM, inside the block, are noted instead of raised (in the main thread;
    elsewhere nothing changes): the block calls the ``check`` it is given where stopping is
    safe, which raises :class:`Interrupted` for the first signal noted, and a signal noted
    after its last call raises when the block ends (D93).  Lanes run so, in the process
    (checked after each block of trials) as in a pool or on Ray: raised from a handler at any
    point, the exception could land inside ``concurrent.futures.wait`` while it holds some
    of the futures' locks (the executor's shutdown then waited for them forever), or inside
    the Python code a compiled call runs to unbox its arguments (a segmentation fault)."""
    noted = []

    def check():
        if noted:
            raise Interrupted(noted[0])

    with _on_signals(lambda signum, _frame: noted.append(signum)):
        yield check
    check()


class LaneErrors(RuntimeError):
    """Some lanes failed; finished lanes are saved.  ``errors`` lists the messages."""

    def __init__(self, errors: list[str]):
        super().__init__("; ".join(errors))
        self.errors = errors


_progress_queue = None


def _init_worker(progress_queue):
    global _progress_queue
    _progress_queue = progress_queue
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C: the parent stops us


def _run_and_store(config: Config, model: str, seed: int, out_dir: Path | None, report):
    """Run one lane, write its file if ``out_dir``; return (table or None, seconds).  With
    ``out_dir`` the lane resumes its checkpoint and keeps it while it runs (D98); its
    seconds then include those of its earlier runs."""
    if out_dir is None:
        start = time.perf_counter()
        table, _ = run_lane_with_agent(config, model, seed, progress=report)
        return table, time.perf_counter() - start
    checkpoint = LaneCheckpoint(checkpoint_path(out_dir, model, seed), config, model, seed)
    table, agent = run_lane_with_agent(config, model, seed, report, checkpoint)
    write_finished_lane(out_dir, model, seed, table, agent)
    checkpoint.remove()
    return None, checkpoint.seconds()


def _lane_job(config_dict: dict, model: str, seed: int, out_dir: str | None):
    """Worker entry point."""
    report = (lambda n: _progress_queue.put(n)) if _progress_queue is not None else None
    return _run_and_store(
        Config.from_dict(config_dict),
        model,
        seed,
        Path(out_dir) if out_dir is not None else None,
        report,
    )


def _compile_agent_step(config_dict: dict, model: str, seed: int, name: str):
    """Worker entry point: compile one of the agent's per-step functions (D86) for the
    types of this lane (:func:`terl.engine.steps.compile_agent_step`)."""
    lane = Lane(Config.from_dict(config_dict), model, seed)
    compile_agent_step(name, lane.agent, lane.hp, lane.grid, lane.buf, np.random.default_rng(0))


def _compile_first(pool, jobs, say, check):
    """On an empty cache: the agent's two per-step functions, side by side in two workers,
    before any lane, which would otherwise compile both in every worker at once (~24 s
    and ~15 s of one core each here).  A failure here is left to the lanes to report;
    ``check`` (:func:`signals_deferred`) stops on a signal."""
    lanes = [(j, m, s) for j in jobs for m, s in j.todo if m not in BASELINES]
    if not lanes or agent_step_is_compiled():
        return
    say("compiling the agent's step (once per machine and terl source, about a minute)")
    job, model, seed = lanes[0]
    lane = (job.config.to_dict(), model, seed)
    pending = [pool.submit(_compile_agent_step, *lane, name) for name in ("step", "start")]
    while pending:
        _, pending = wait(pending, timeout=0.2)
        check()


#: the environment variable that sets the number of parallel lanes of a command that names
#: none (D90): a job script's share of a shared machine, or a test suite whose own workers
#: already fill the cores
WORKERS_VARIABLE = "TERL_WORKERS"


def default_workers() -> int:
    """The parallel lanes of a run that names none: ``$TERL_WORKERS`` where it is set (a
    positive integer, else :class:`ConfigError` naming it), else the cores this process may
    use.  The number changes no result, only how many lanes run at once."""
    value = os.environ.get(WORKERS_VARIABLE, "").strip()
    if value:
        if not value.isdecimal() or int(value) < 1:
            raise ConfigError(
                f"{WORKERS_VARIABLE}={value!r} is not allowed: set it to a positive integer "
                "(the number of lanes that run at once), or unset it to use every core"
            )
        return int(value)
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@dataclass
class _Job:
    """One config's lanes and its bookkeeping."""

    config: Config
    run_dir: Path | None
    label: str = ""
    todo: list = field(default_factory=list)
    done: list = field(default_factory=list)
    seconds: dict = field(default_factory=dict)
    tables: dict = field(default_factory=dict)
    errors: list = field(default_factory=list)
    started: str = ""

    def save_metadata(self, workers, finished=None):
        if self.run_dir is not None:
            write_metadata(
                self.run_dir,
                self.config,
                self.started,
                finished,
                self.done,
                self.errors,
                workers,
                self.seconds,
            )


def run_experiment(
    config: Config,
    out_dir: str | Path | None = None,
    workers: int | None = None,
    progress: bool = True,
    allow_code_change: bool = False,
    executor: str = "local",
    address: str | None = None,
) -> pa.Table:
    """Run all lanes of ``config``; return the per-trial table of every lane.

    With ``out_dir`` the run is stored there (and resumed if it already holds
    finished lanes of the same config); without, nothing is written.
    ``workers`` defaults to the number of cores.  Resuming a run started by a
    different package source is refused unless ``allow_code_change``.
    """
    return run_many(
        [(config, out_dir)],
        workers,
        progress,
        allow_code_change=allow_code_change,
        executor=executor,
        address=address,
    )[0]


def run_many(
    runs,
    workers: int | None = None,
    progress: bool = True,
    label: str | None = None,
    allow_code_change: bool = False,
    executor: str = "local",
    address: str | None = None,
    labels: list[str] | None = None,
) -> list[pa.Table]:
    """Run several ``(config, out_dir)`` pairs through one executor and one progress bar
    (trials and lanes done, ETA).  ``labels`` name each run in failure messages [default:
    its directory, else its experiment].  ``workers``: parallel lanes of the local
    executor, the CPUs of a local Ray instance [default: :func:`default_workers`]."""
    check_runs([config for config, _ in runs], executor, address)
    workers = workers or default_workers()
    with ExitStack() as locks, stop_on_signals():
        for _, out_dir in runs:
            if out_dir is not None:
                locks.enter_context(directory_lock(Path(out_dir)))
        return _run_locked(
            runs, workers, progress, label, allow_code_change, executor, address, labels
        )


def check_runs(configs, executor: str = "local", address: str | None = None) -> None:
    """Before any work: the executor, what the configs alone cannot check (the plant's
    validation) and whether a lane fits in memory."""
    check_executor(executor, address)
    for config in configs:
        PLANTS[config.experiment.plant].validate(config)
        if any(m in BASELINES for m in config.experiment.models):
            from .sac_lane import import_sb3

            import_sb3()
        check_lane_memory(config)


def finished_lanes(run_dir: Path, lanes) -> list[str]:
    """The keys (``MODEL__seedN``) of ``lanes`` whose files are intact; a damaged one is
    named in a warning and left to run again (docs/faults.md)."""
    done, unchecked = [], 0
    for model, seed in lanes:
        path = lane_path(run_dir, model, seed)
        if not path.exists():
            continue
        try:
            unchecked += not verify_lane(path)
        except CorruptLaneError as err:
            warnings.warn(f"{err}. Recomputing it now", stacklevel=2)
            continue
        done.append(f"{model}__seed{seed}")
    unchecked_lanes_warning(run_dir, unchecked)
    return done


def _run_locked(runs, workers, progress, label, allow_code_change, executor, address, labels):
    jobs = []
    for i, (config, out_dir) in enumerate(runs):
        run_dir = Path(out_dir) if out_dir is not None else None
        name = (
            labels[i]
            if labels is not None
            else str(run_dir)
            if run_dir is not None
            else config.experiment.name
        )
        job = _Job(config, run_dir, name, started=now())
        lanes = [(m, s) for m in config.experiment.models for s in config.experiment.seeds]
        if job.run_dir is not None:
            prepare_run_dir(job.run_dir, config, allow_code_change)
            job.done = finished_lanes(job.run_dir, lanes)
            job.seconds = {
                k: v for k, v in previous_lane_seconds(job.run_dir).items() if k in job.done
            }
        job.todo = [(m, s) for m, s in lanes if f"{m}__seed{s}" not in job.done]
        jobs.append(job)
    n_todo = sum(len(j.todo) for j in jobs)
    workers = max(1, min(workers, n_todo or 1))  # run_many resolved the default
    for job in jobs:
        job.save_metadata(workers)
    if label is None:
        label = (
            f"{jobs[0].config.experiment.name} [{jobs[0].config.preset}]"
            if len(jobs) == 1
            else f"{len(jobs)} experiments"
        )
    total = sum(lane_trial_count(j.config) * len(j.todo) for j in jobs)
    lanes = sum(len(j.todo) for j in jobs)
    with Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("trials"),
        TextColumn("lanes {task.fields[lanes]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        disable=not progress,
    ) as bar:
        task = bar.add_task("trials", total=total, lanes=f"0/{lanes}")
        count = {"done": 0}

        def lane_over():
            count["done"] += 1
            bar.update(task, lanes=f"{count['done']}/{lanes}")

        def finished(job, model, seed, result):
            table, seconds = result
            key = f"{model}__seed{seed}"
            job.done.append(key)
            job.seconds[key] = round(seconds, 3)
            if table is not None:
                job.tables[(model, seed)] = table
            job.save_metadata(workers)
            lane_over()

        def failed(job, model, seed, err):
            message = f"{job.label}: {model} seed {seed}: {type(err).__name__}: {err}"
            job.errors.append(message)
            job.save_metadata(workers)
            bar.console.print(f"[red]lane failed:[/] {message}")
            lane_over()

        if executor == "ray":
            _run_ray(jobs, workers, address, bar, task, finished, failed)
        elif workers == 1:
            for job in jobs:
                for model, seed in job.todo:
                    _run_in_process(job, model, seed, bar, task, finished, failed)
        else:
            _run_pool(jobs, workers, bar, task, finished, failed)
    for job in jobs:
        job.save_metadata(workers, finished=now())
    errors = [e for job in jobs for e in job.errors]
    if errors:
        raise LaneErrors(errors)
    return [
        load_results(j.run_dir)
        if j.run_dir is not None
        else pa.concat_tables([j.tables[lane] for lane in j.todo])
        for j in jobs
    ]


#: the cost weight of a SAC lane's trial in :func:`lanes_longest_first`, as experts: an SB3
#: SAC step with learning costs ~30 ms here, a TERL step of 10 experts ~50 us plus the env's
BASELINE_COST = 100


def lanes_longest_first(jobs) -> list[tuple[int, str, int]]:
    """(job index, model, seed) of every lane to run, the costliest first (trials x experts,
    a proxy of its time), so that the last lanes to start are short ones and no worker
    idles long at the end.  Lanes of equal cost go seed by seed (every model and run of
    seed 0, then of seed 1, ...), so that a run stopped part way holds whole seeds, which
    its models can be compared on.  The order changes no result: each lane depends on its
    seed alone."""

    def cost(lane):
        config = jobs[lane[0]].config
        weight = BASELINE_COST if lane[1] in BASELINES else lane_experts(lane[1], config)
        return lane_trial_count(config) * weight

    lanes = ((i, m, s) for i, job in enumerate(jobs) for m, s in job.todo)
    return sorted(lanes, key=lambda lane: (-cost(lane), lane[2]))


def _lane_submissions(jobs, absolute=False):
    """((config dict, model, seed, run directory or None), (job, model, seed)) of every lane
    to run, in :func:`lanes_longest_first` order: the arguments of :func:`_lane_job` and the
    key its result is filed under; ``absolute``: the run directory resolved (Ray workers)."""
    config_dicts = [job.config.to_dict() for job in jobs]
    for i, model, seed in lanes_longest_first(jobs):
        job = jobs[i]
        out = (
            None if job.run_dir is None else str(job.run_dir.resolve() if absolute else job.run_dir)
        )
        yield (config_dicts[i], model, seed, out), (job, model, seed)


def _run_in_process(job, model, seed, bar, task, finished, failed):
    """One lane in this process.  A compiled lane notes SIGINT and SIGTERM and stops after
    its current block of trials (:func:`signals_deferred`, D93); SB3's lanes, Python
    throughout with blocks of minutes, stop at once as before."""
    deferred = nullcontext(lambda: None) if model in BASELINES else signals_deferred()
    with deferred as check:

        def advance(n: int):
            bar.advance(task, n)
            check()  # between two compiled blocks of trials

        lane = partial(_run_and_store, job.config, model, seed, job.run_dir, advance)
        _record_lane(job, model, seed, lane, finished, failed)


def _record_lane(job, model, seed, result_of, finished, failed):
    """``finished`` with the lane's result (``result_of()``), or ``failed`` with its error,
    after which the other lanes go on; a :class:`StorageError` stops the run (no other lane
    could be stored either)."""
    try:
        result = result_of()
    except StorageError:
        raise
    except Exception as err:
        failed(job, model, seed, err)
        return
    finished(job, model, seed, result)


def _run_pool(jobs, workers, bar, task, finished, failed):
    ctx = mp.get_context("spawn")
    progress_queue = ctx.Queue()

    def drain():
        while True:
            try:
                bar.advance(task, progress_queue.get_nowait())
            except queue_module.Empty:
                return

    with ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(progress_queue,)
    ) as pool:
        try:
            with signals_deferred() as check:
                if workers > 1:
                    _compile_first(
                        pool, jobs, lambda text: bar.disable or bar.console.print(text), check
                    )
                submissions = _lane_submissions(jobs)
                futures = {pool.submit(_lane_job, *args): key for args, key in submissions}
                pending = set(futures)
                while pending:
                    done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                    drain()
                    for future in done:
                        _record_lane(*futures[future], future.result, finished, failed)
                    check()  # the lanes that ended are recorded first
        except BaseException:  # a signal, a disk that cannot be written: stop every lane
            workers = list(pool._processes.values())  # (Python 3.14: pool.terminate_workers())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in workers:
                process.terminate()
            raise
    drain()


def _run_ray(jobs, workers, address, bar, task, finished, failed):
    """One Ray task per lane; uses an already initialised Ray, else starts a local instance
    (``workers`` CPUs) or connects to ``address``.  Workers write their lane files into
    the run directories, which every node must see."""
    ray = import_ray()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started_here = not ray.is_initialized()
    if started_here:
        try:
            ray.init(
                **({"address": address} if address else {"num_cpus": workers}),
                include_dashboard=False,
                logging_level="WARNING",
            )
        except (ConnectionError, RuntimeError) as err:
            raise ExecutorError(f"cannot start or reach Ray (address {address!r}): {err}") from None
    with signals_deferred() as check:  # ray.init replaced the SIGTERM handler with its own
        _run_ray_tasks(ray, jobs, bar, task, finished, failed, started_here, check)


def _run_ray_tasks(ray, jobs, bar, task, finished, failed, started_here, check):
    lane = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES)(_lane_job)
    refs = {}
    try:
        for args, key in _lane_submissions(jobs, absolute=True):  # each one cancellable below
            refs[lane.remote(*args)] = key
            check()
        pending = list(refs)
        while pending:
            check()
            done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
            for ref in done:
                job, model, seed = refs[ref]
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as err:  # the lane's own exception
                    if isinstance(err.cause, StorageError):  # no other lane could be stored
                        raise err.cause from None
                    failed(job, model, seed, err.cause if err.cause is not None else err)
                    continue
                except ray.exceptions.RayError as err:  # worker lost beyond the retries
                    failed(job, model, seed, err)
                    continue
                bar.advance(task, lane_trial_count(job.config))
                finished(job, model, seed, result)
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()
