"""Runs on disk: resume after interruption, config checks, failing lanes."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from terl import Config, ConfigError, load_results, make_config, run_experiment
from terl.config import apply_overrides
from terl.experiments.lane import Lane, NumericalError, run_lane, run_lane_with_agent
from terl.experiments.runner import LaneErrors
from terl.experiments.store import lane_path, load_agent

from conftest import assert_checkpoints_resume, cli, tables_equal

ARGS = [
    "run",
    "same",
    "--seeds",
    "3",
    "--models",
    "SIM,TERL",
    "--workers",
    "1",
    "--no-progress",
    "--set",
    "experiment.trials_per_task=[150, 150]",
    "--set",
    "experiment.forgetting_trials=5",
]


@pytest.mark.slow
def test_resume_after_kill_equals_uninterrupted_run(tmp_path):
    interrupted, clean = tmp_path / "interrupted", tmp_path / "clean"
    proc = subprocess.Popen(
        [sys.executable, "-m", "terl.cli", *ARGS, "--out", str(interrupted)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    lanes = interrupted / "lanes"
    deadline = time.time() + 120
    while time.time() < deadline and not (lanes.is_dir() and any(lanes.glob("*.parquet"))):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = sorted(p.name for p in lanes.glob("*.parquet"))
    assert 1 <= len(done) < 6, done  # killed mid-run, with finished lanes on disk
    (lanes / ".TERL__seed2.parquet.999.tmp").write_bytes(b"PAR1 half-written")  # stale temp file
    meta = json.loads((interrupted / "run.json").read_text())
    assert meta["finished"] is None
    resumed = cli(*ARGS, "--out", str(interrupted))
    assert resumed.returncode == 0, resumed.stderr
    assert cli(*ARGS, "--out", str(clean)).returncode == 0
    assert tables_equal(load_results(interrupted), load_results(clean))
    meta = json.loads((interrupted / "run.json").read_text())
    assert meta["finished"] and len(meta["lanes_done"]) == 6 and meta["git_revision"]
    saved = load_agent(interrupted, "TERL", 1)  # the final parameters are saved beside
    _, agent = run_lane_with_agent(Config.from_toml(interrupted / "config.toml"), "TERL", 1)
    assert set(saved) == set(agent._fields)
    for name, value in agent._asdict().items():
        np.testing.assert_array_equal(saved[name], value)


@pytest.mark.parametrize("model", ["TERL", "SIM"])
def test_a_lane_stopped_mid_block_resumes_its_checkpoint_bit_for_bit(
    model, tiny_config, tmp_path, monkeypatch
):
    # chunks of one trial: 6 learning trials of C, its test (2), 6 of D, the tests (2 + 2);
    # stopped inside the first block, inside its forgetting test, inside the second block
    assert_checkpoints_resume(tiny_config, model, [3, 7, 11], tmp_path, monkeypatch)


def test_an_interleaved_lane_resumes_its_checkpoint_bit_for_bit(tmp_path, monkeypatch):
    # its one learning block's tasks are drawn when the lane starts, from the schedule stream
    config = make_config(
        "interleaved",
        seeds=[0],
        models=["TERL"],
        overrides=[
            "experiment.trials_per_task=[8]",
            "experiment.forgetting_trials=1",
            "arm.timeout=200",
        ],
    )
    assert_checkpoints_resume(config, "TERL", [5, 9], tmp_path, monkeypatch)


def test_a_signal_keeps_the_running_lanes_checkpoint_and_the_rerun_resumes_it(
    tiny_config, tmp_path, monkeypatch
):
    from terl.experiments import lane as lane_module
    from terl.experiments import store
    from terl.experiments.runner import Interrupted
    from terl.experiments.store import checkpoint_path

    config = apply_overrides(tiny_config, ["experiment.seeds=[0]", "experiment.models=['TERL']"])
    clean = run_experiment(config, tmp_path / "clean", workers=1, progress=False)  # chunks of 50
    monkeypatch.setattr(lane_module, "CHUNK", 1)
    monkeypatch.setattr(store, "CHECKPOINT_SECONDS", 0.0)  # a checkpoint after every chunk
    trials, calls = Lane.trials, []

    def trials_then_sigint(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 9:  # noted, and raised after this chunk (D93)
            os.kill(os.getpid(), signal.SIGINT)
        return trials(self, *args, **kwargs)

    monkeypatch.setattr(Lane, "trials", trials_then_sigint)
    run_dir = tmp_path / "run"
    with pytest.raises(Interrupted):
        run_experiment(config, run_dir, workers=1, progress=False)
    path = checkpoint_path(run_dir, "TERL", 0)
    assert path.exists() and not lane_path(run_dir, "TERL", 0).exists()
    saved = dict(np.load(path))  # as if the lane had run 1000 s before the signal
    meta = json.loads(str(saved.pop("meta")))
    assert meta["position"] == [2, 1]  # 6 trials of C, its 2 test trials, 1 of D
    meta["seconds"] = 1000.0
    np.savez(path, meta=np.array(json.dumps(meta)), **saved)
    monkeypatch.setattr(Lane, "trials", trials)
    resumed = run_experiment(config, run_dir, workers=1, progress=False)
    assert tables_equal(resumed, clean) and not path.exists()
    lane_seconds = json.loads((run_dir / "run.json").read_text())["lane_seconds"]
    assert 1000 < lane_seconds["TERL__seed0"] < 1100  # the earlier run's seconds and this one's


def test_a_checkpoint_of_another_lane_is_ignored_with_a_warning(tiny_config, tmp_path):
    from terl.experiments.store import LaneCheckpoint, checkpoint_path

    path = checkpoint_path(tmp_path, "TERL", 0)
    path.parent.mkdir()
    lane = Lane(tiny_config, "SIM", 0)
    LaneCheckpoint(path, tiny_config, "SIM", 0).write(lane, (1, 0), {}, None)
    with pytest.warns(UserWarning, match="written for another config, model or seed"):
        assert LaneCheckpoint(path, tiny_config, "TERL", 0).load() is None
    path.write_bytes(b"not a pickle")
    with pytest.warns(UserWarning, match="cannot be read"):
        assert LaneCheckpoint(path, tiny_config, "TERL", 0).load() is None


def test_run_dir_with_another_config_is_refused(tiny_config, tmp_path):
    run_experiment(tiny_config, tmp_path, workers=1, progress=False)
    other = make_config(
        "similar", seeds=[0], models=["SIM"], overrides=["experiment.trials_per_task=[3, 3]"]
    )
    with pytest.raises(ConfigError, match="different config"):
        run_experiment(other, tmp_path, workers=1, progress=False)


def test_finished_lanes_are_skipped(tiny_config, tmp_path):
    first = run_experiment(tiny_config, tmp_path, workers=1, progress=False)
    path = lane_path(tmp_path, "SIM", 0)
    stamp = os.stat(path).st_mtime_ns
    again = run_experiment(tiny_config, tmp_path, workers=2, progress=False)
    assert os.stat(path).st_mtime_ns == stamp and tables_equal(first, again)


def test_non_finite_values_name_the_lane_block_trial_step_and_quantity():
    cfg = make_config(
        "similar",
        seeds=[0],
        models=["SIM"],
        overrides=["experiment.trials_per_task=[5, 5]", "agent.eta_critic=1e308"],
    )
    with pytest.raises(
        NumericalError,
        match=r"lane SIM seed 0: the TD error delta_t \(eq. 12\) "
        r"became NaN or inf at step [1-9]\d* of trial \d+ of "
        r"block 0 \(learning C\) \(task C, learning\)",
    ):
        run_lane(cfg, "SIM", 0)
    lane = Lane(cfg, "SIM", 0)
    lane.agent.W_A[:, 0, 1] = (
        np.nan
    )  # a broken weight (feature-major: [d, e, j]): a_0 is NaN, so is the posture at t = 1
    with pytest.raises(
        NumericalError,
        match=r"the posture s_t \(after the executed action "
        r"a_\{t-1\}\) became NaN or inf at step 1 of trial 7 "
        r"of my block \(task D, frozen\)",
    ):
        lane.trials(np.array([1]), False, block="my block", first_trial=7)


def test_a_non_finite_lane_is_reported_and_recorded(tmp_path):
    cfg = make_config(
        "similar",
        seeds=[0],
        models=["SIM"],
        overrides=["experiment.trials_per_task=[5, 5]", "agent.eta_critic=1e308"],
    )
    with pytest.raises(LaneErrors, match="lane SIM seed 0"):
        run_experiment(cfg, tmp_path, workers=2, progress=False)
    assert json.loads((tmp_path / "run.json").read_text())["errors"]


def test_a_failing_lane_keeps_the_finished_ones(tiny_config, tmp_path, monkeypatch):
    import terl.experiments.runner as runner

    def run_lane_failing_for_terl(config, model, seed, progress=None, checkpoint=None):
        if model == "TERL":
            raise NumericalError(f"lane {model} seed {seed}: a non-finite value")
        return run_lane_with_agent(config, model, seed, progress, checkpoint)

    monkeypatch.setattr(runner, "run_lane_with_agent", run_lane_failing_for_terl)
    with pytest.raises(LaneErrors) as err:
        run_experiment(tiny_config, tmp_path, workers=1, progress=False)
    assert len(err.value.errors) == 2
    assert lane_path(tmp_path, "SIM", 0).exists() and lane_path(tmp_path, "SIM", 1).exists()
    assert not lane_path(tmp_path, "TERL", 0).exists()
    meta = json.loads((tmp_path / "run.json").read_text())
    assert len(meta["errors"]) == 2 and len(meta["lanes_done"]) == 2


def test_resuming_a_run_started_by_other_code_is_refused(tiny_config, tmp_path):
    from terl._source import source_hash
    from terl.experiments.store import CodeChangedError

    small = apply_overrides(tiny_config, ["experiment.seeds=[0]", "experiment.models=['SIM']"])
    run_experiment(small, tmp_path, workers=1, progress=False)
    meta_path = tmp_path / "run.json"
    meta = json.loads(meta_path.read_text())
    assert meta["source_hash"] == source_hash() and meta["source_hashes"] == [source_hash()]
    meta["source_hash"], meta["source_hashes"] = "0123456789abcdef", ["0123456789abcdef"]
    meta_path.write_text(json.dumps(meta))  # as if an edited package had started the run
    with pytest.raises(
        CodeChangedError,
        match=rf"started by terl source 0123456789abcdef, this is "
        rf"{source_hash()}.*--allow-code-change",
    ):
        run_experiment(small, tmp_path, workers=1, progress=False)
    with pytest.warns(UserWarning, match="--allow-code-change"):
        run_experiment(small, tmp_path, workers=1, progress=False, allow_code_change=True)
    assert json.loads(meta_path.read_text())["source_hashes"] == ["0123456789abcdef", source_hash()]


def test_agent_files_of_the_expert_major_layout_still_load(tiny_config, tmp_path):
    """Lane agent files written before the feature-major weights (D60) hold W_A as
    (E, J, D) and W_C as (E, D); Lane.trained transposes them."""
    small = apply_overrides(tiny_config, ["experiment.seeds=[0]", "experiment.models=['TERL']"])
    run_experiment(small, tmp_path, workers=1, progress=False)
    saved = load_agent(tmp_path, "TERL", 0)
    legacy = {**saved, "W_A": saved["W_A"].transpose(1, 2, 0), "W_C": saved["W_C"].T}
    assert legacy["W_A"].shape != saved["W_A"].shape
    np.savez(tmp_path / "lanes" / "TERL__seed0.agent.npz", **legacy)
    lane = Lane.trained(small, tmp_path, "TERL", 0)
    for name, value in saved.items():
        np.testing.assert_array_equal(getattr(lane.agent, name), value, err_msg=name)
    legacy["W_A"] = legacy["W_A"][:, :1]  # a shape no layout explains is refused
    np.savez(tmp_path / "lanes" / "TERL__seed0.agent.npz", **legacy)
    with pytest.raises(ValueError, match="the saved W_A of TERL seed 0 has shape"):
        Lane.trained(small, tmp_path, "TERL", 0)


def test_agent_files_written_before_d96_still_load(tiny_config, tmp_path):
    """Agent files written before D96 hold ``trained`` (bool) instead of ``learning_trials``,
    and those written before D71 no ``failure_steps``: a trained task counts one learning
    trial, an untrained none, and the missing run is zero."""
    small = apply_overrides(tiny_config, ["experiment.seeds=[0]", "experiment.models=['TERL']"])
    run_experiment(small, tmp_path, workers=1, progress=False)
    saved = load_agent(tmp_path, "TERL", 0)
    assert saved["learning_trials"].max() > 1
    legacy = {k: v for k, v in saved.items() if k not in ("learning_trials", "failure_steps")}
    legacy["trained"] = saved["learning_trials"] > 0
    np.savez(tmp_path / "lanes" / "TERL__seed0.agent.npz", **legacy)
    lane = Lane.trained(small, tmp_path, "TERL", 0)
    np.testing.assert_array_equal(lane.agent.learning_trials, legacy["trained"].astype(int))
    np.testing.assert_array_equal(lane.agent.failure_steps, 0.0)
    np.testing.assert_array_equal(lane.agent.W_A, saved["W_A"])


def test_lanes_longest_first_orders_by_trials_times_experts():
    """The pool starts the costliest lanes first (trials x experts); equal costs go seed by
    seed, each seed's in the runs' order; every lane to run appears once."""
    from types import SimpleNamespace

    from terl.experiments.runner import lanes_longest_first

    small = make_config("same", seeds=[0, 1], models=["SIM", "TERL"])
    big = make_config("six-tasks", seeds=[0], models=["EXP", "TERL"])
    jobs = [
        SimpleNamespace(config=small, todo=[("SIM", 0), ("TERL", 0), ("SIM", 1), ("TERL", 1)]),
        SimpleNamespace(config=big, todo=[("EXP", 0), ("TERL", 0)]),
    ]
    order = lanes_longest_first(jobs)
    assert order == [
        (1, "TERL", 0),
        (1, "EXP", 0),
        (0, "TERL", 0),
        (0, "TERL", 1),
        (0, "SIM", 0),
        (0, "SIM", 1),
    ]
    # a run's lanes come model by model; two models of one cost interleave by seed
    sac = make_config("metaworld", seeds=[0, 1, 2], models=["SAC-FT", "SAC-ST"])
    todo = [(m, s) for m in ("SAC-FT", "SAC-ST") for s in (0, 1, 2)]
    order = lanes_longest_first([SimpleNamespace(config=sac, todo=todo)])
    assert order == [(0, m, s) for s in (0, 1, 2) for m in ("SAC-FT", "SAC-ST")]


def test_an_empty_cache_compiles_the_agents_step_first_side_by_side(monkeypatch):  # D86
    import concurrent.futures

    import terl.experiments.runner as runner

    class Pool:  # runs each submission here, recording it
        def __init__(self):
            self.calls = []

        def submit(self, fn, *args):
            self.calls.append((fn.__name__, *args[1:]))
            future = concurrent.futures.Future()
            future.set_result(None)
            return future

    def job(models):
        config = make_config("similar", seeds=[3], models=models)
        return runner._Job(config, None, "x", started="now", todo=[(m, 3) for m in models])

    said = []
    for compiled, models, expected in [
        (
            False,
            ["SIM", "TERL"],
            [("_compile_agent_step", "SIM", 3, "step"), ("_compile_agent_step", "SIM", 3, "start")],
        ),
        (True, ["SIM", "TERL"], []),  # the cache holds them: nothing
    ]:
        monkeypatch.setattr(runner, "agent_step_is_compiled", lambda c=compiled: c)
        pool = Pool()
        checks = []
        runner._compile_first(pool, [job(models)], said.append, lambda c=checks: c.append(1))
        assert pool.calls == expected and len(checks) == bool(expected)  # D93: checked once
    assert len(said) == 1 and "compiling" in said[0]
    # what a worker runs: the entry point of the lane's own types
    calls = []
    monkeypatch.setattr(runner, "compile_agent_step", lambda name, *a: calls.append((name, a)))
    config = make_config("similar", seeds=[3], models=["EXP"])
    runner._compile_agent_step(config.to_dict(), "EXP", 3, "step")
    assert calls[0][0] == "step" and calls[0][1][0].W_A.shape == (441, 2, 2)  # EXP: 2 experts


@pytest.mark.slow
def test_a_pool_on_an_empty_cache_says_it_compiles_first(tiny_config, monkeypatch, capsys):  # D86
    import terl.experiments.runner as runner

    monkeypatch.setattr(runner, "agent_step_is_compiled", lambda: False)  # in this process
    table = run_experiment(tiny_config, workers=2, progress=True)
    assert "compiling the agent's step" in capsys.readouterr().out
    assert tables_equal(table, run_experiment(tiny_config, workers=1, progress=False))


def test_terl_workers_sets_the_default_pool_and_a_bad_value_is_refused(
    tiny_config, tmp_path, monkeypatch
):
    """D90: $TERL_WORKERS is the number of parallel lanes of a run that names none; a value
    that is not a positive integer is refused, by the CLI before any work."""
    import terl.experiments.runner as runner

    monkeypatch.setenv("TERL_WORKERS", "3")
    assert runner.default_workers() == 3
    monkeypatch.delenv("TERL_WORKERS")
    assert runner.default_workers() == len(os.sched_getaffinity(0))
    for bad in ("0", "-2", "two", "1.5"):
        monkeypatch.setenv("TERL_WORKERS", bad)
        with pytest.raises(ConfigError, match=f"TERL_WORKERS='{bad}' is not allowed"):
            run_experiment(tiny_config, tmp_path / "run", progress=False)
        result = cli("run", "same", "--out", tmp_path / "cli")
        assert result.returncode == 2 and f"TERL_WORKERS='{bad}' is not allowed" in result.stderr
        assert not (tmp_path / "cli").exists()
    assert cli("run", "same", "--workers", "1", "--help").returncode == 0
