import os
import sys

import numpy as np
import pytest

# D89: the suite's processes write Python's bytecode caches whatever the machine's
# PYTHONDONTWRITEBYTECODE (this one sets it): its ~80 processes would otherwise each compile
# every module they import again (import terl.cli, terl.analysis.report and ray: 14 s from
# source, 4 s from the caches here); set before the warm-up, the workers and the
# subprocesses start, which inherit it
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False
# a subprocess that crashes (a signal, not an exception) prints its Python stack to stderr,
# which the tests show when they fail
os.environ.setdefault("PYTHONFAULTHANDLER", "1")
# D90: a run that names no --workers runs its lanes in the test's own process (and the
# reproduction report its snapshot figures): the suite's workers already fill the cores, and
# each pool would start processes that import terl and load the compiled code again.  The
# tests of the pool name their workers
os.environ["TERL_WORKERS"] = "1"

# terl's own headless rule (terl.envs.icub._mujoco), before any test module imports mujoco:
# MuJoCo picks its GL backend on import, and GLFW without a display aborts the process at
# the first offscreen render
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from terl import make_config  # noqa: E402  (after the environment above)


@pytest.fixture
def tiny_config():
    """Two tasks, a few short trials: seconds per lane."""
    return make_config(
        "similar",
        seeds=[0, 1],
        models=["SIM", "TERL"],
        overrides=[
            "experiment.trials_per_task=[6, 6]",
            "experiment.forgetting_trials=2",
            "arm.timeout=200",
        ],
    )


def tables_equal(a, b) -> bool:
    return a.schema == b.schema and a.equals(b)


class Interrupted(Exception):
    """What :func:`assert_checkpoints_resume` raises to stop a lane between two chunks."""


def assert_checkpoints_resume(config, model, stops, tmp_path, monkeypatch) -> None:
    """D98: a lane of one trial per chunk, stopped after ``stop`` chunks (for each of
    ``stops``) and run again from its checkpoint (written after every chunk), gives the
    uninterrupted lane's records and final parameters bit for bit; the rerun reports the
    restored trials to its progress first, and every trial once in all."""
    from terl.experiments import lane as lane_module
    from terl.experiments.store import LaneCheckpoint, checkpoint_path

    monkeypatch.setattr(lane_module, "CHUNK", 1)
    table, agent = lane_module.run_lane_with_agent(config, model, 0)
    total = lane_module.lane_trial_count(config)
    for stop in stops:
        run_dir = tmp_path / f"stop{stop}"
        path = checkpoint_path(run_dir, model, 0)
        path.parent.mkdir(parents=True)
        reports: list[int] = []

        def stop_after(n, reports=reports, stop=stop):
            reports.append(n)
            if len(reports) == stop:  # after the checkpoint of chunk `stop`
                raise Interrupted

        with pytest.raises(Interrupted):
            lane_module.run_lane_with_agent(
                config, model, 0, stop_after, LaneCheckpoint(path, config, model, 0, every=0)
            )
        reports.clear()
        checkpoint = LaneCheckpoint(path, config, model, 0, every=0)
        resumed, resumed_agent = lane_module.run_lane_with_agent(
            config, model, 0, reports.append, checkpoint
        )
        assert reports[0] == stop and sum(reports) == total, (stop, reports)
        assert checkpoint.earlier_seconds > 0
        assert tables_equal(resumed, table), stop
        for name, value in agent._asdict().items():
            np.testing.assert_array_equal(resumed_agent._asdict()[name], value, err_msg=name)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def synthetic_table(experiment: str, blocks: dict):
    """A results table from hand-made curves: {(model, phase, block, task): (seeds, trials)}."""
    import pyarrow as pa

    from terl.experiments.store import SCHEMA

    rows = []
    for (model, phase, block, task), steps in blocks.items():
        for seed, curve in enumerate(np.asarray(steps)):
            for trial, n in enumerate(curve):
                rows.append(
                    {
                        "experiment": experiment,
                        "preset": "reproduce",
                        "model": model,
                        "seed": seed,
                        "phase": phase,
                        "block": block,
                        "task": task,
                        "trial": trial,
                        "steps": int(n),
                        "reward": float(n < 600),
                        "outcome": "target" if n < 600 else "timeout",
                        "actor_prior": [1.0],
                        "critic_prior": [1.0],
                        "actor_frozen": [False],
                        "critic_frozen": [False],
                        "actor_learning": [1.0],
                        "critic_learning": [1.0],
                        "copied": [-1, -1, -1, -1],
                    }
                )
    return pa.Table.from_pylist(rows, schema=SCHEMA)


def paper_layout(agent, name: str):
    """An AgentState field in the paper's indexing: the feature-major expert weights as
    W^A (expert, joint, feature) and W^C (expert, feature); other fields as stored."""
    from terl.kernel.equations import expert_weights

    W_A, W_C = expert_weights(agent)
    return {"W_A": W_A, "W_C": W_C}.get(name, getattr(agent, name))


def cli(*args, cwd=None):
    """``terl ARGS`` in this process (click's test runner), from the folder ``cwd`` if given,
    with ``returncode``, ``stdout`` and ``stderr`` as from a subprocess (an exception's
    traceback at the end of ``stderr``).  Most CLI tests run so (D90): a subprocess would
    import terl and load the compiled code again (~5 s each); the default job, signals,
    killed processes and a second checkout run ``python -m terl.cli`` in a subprocess."""
    import contextlib
    import traceback
    from types import SimpleNamespace

    from click.testing import CliRunner

    from terl.cli import main

    with contextlib.chdir(cwd) if cwd is not None else contextlib.nullcontext():
        result = CliRunner().invoke(main, [str(a) for a in args])
    stderr = result.stderr
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        stderr += "".join(traceback.format_exception(result.exception))
    return SimpleNamespace(returncode=result.exit_code, stdout=result.stdout, stderr=stderr)


def refuse_broken_loadgroup(config, workers):
    """pytest-xdist 3.8 under pytest 9.2 ignores every ``xdist_group`` mark
    (pytest-dev/pytest-xdist#1386): the Ray tests would then start clusters side by side and
    module fixtures run once per worker.  Such a run (``workers`` > 0) is refused with the fix."""
    if getattr(config.option, "dist", "no") != "loadgroup" or not workers:
        return
    import xdist
    from packaging.version import Version

    if Version(pytest.__version__) >= Version("9.2") and Version(xdist.__version__) <= Version(
        "3.8.0"
    ):
        raise pytest.UsageError(
            f"pytest {pytest.__version__} with pytest-xdist {xdist.__version__} ignores "
            "--dist loadgroup's groups (pytest-dev/pytest-xdist#1386): install the test "
            "extra with -c constraints.txt (pytest 9.1), or run in one process with -n 0"
        )


def pytest_configure(config):
    """Under ``pytest -n N`` (N > 1): compile the agent and the trial loops before the
    workers start, stage by stage and side by side in N processes (tests/warmup.py), so that
    no two workers compile the same function; nothing when the cache already holds them
    (``terl._jit.cached``: then the warm-up would only load them, a few seconds)."""
    import subprocess
    import time
    from pathlib import Path

    from terl._jit import REFERENCE, cached

    from warmup import STAGES, WARMED

    workers = getattr(config.option, "numprocesses", None) or 0
    refuse_broken_loadgroup(config, workers)
    if (
        os.environ.get("PYTEST_XDIST_WORKER")
        or REFERENCE
        or not isinstance(workers, int)
        or workers < 2
        or cached(*WARMED)
    ):
        return

    script = Path(__file__).with_name("warmup.py")
    for stage in STAGES:  # the longest first within a stage
        queue, running = list(stage), []
        while queue or running:
            while queue and len(running) < workers:
                running.append(subprocess.Popen([sys.executable, str(script), queue.pop(0)]))
            time.sleep(0.2)
            for part in [p for p in running if p.poll() is not None]:
                if part.returncode:
                    raise RuntimeError(
                        f"tests/warmup.py {part.args[-1]} failed: see its output above"
                    )
                running.remove(part)


def pytest_collection_modifyitems(items):
    """The slow tests first (stable order otherwise): under ``pytest -n N`` the long ones
    then start early and the short ones fill the workers' ends."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
