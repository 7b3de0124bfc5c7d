"""docs/faults.md, row by row: each fault injected for real (a Ray node and a driver
killed, lane files damaged, a second writer, a full and a read-only filesystem mounted
here, signals, hostile configs and agent files) and what terl keeps."""

import errno
import json
import os
import secrets
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from test_runner import ARGS
from test_sweep import lanes

import terl.experiments.runner as runner
from terl import TERL, ConfigError, load_results, make_config, run_experiment
from terl.analysis.history import load_history
from terl.config import Config
from terl.experiments.lane import Lane
from terl.experiments.store import (
    TEMPORARY,
    AgentFileError,
    CorruptLaneError,
    DirectoryInUseError,
    NotWritableError,
    agent_path,
    checksum_path,
    directory_lock,
    lane_path,
    verify_lane,
)
from terl.studies.sweep import make_sweep, run_sweeps

from conftest import cli, tables_equal

RAY = Path(sys.executable).with_name("ray")


def wait_for(condition, what: str, limit: float = 180):
    """Poll ``condition`` until true; a guard against a hang, not a speed check."""
    deadline = time.time() + limit
    while not condition():
        if time.time() > deadline:
            pytest.fail(f"gave up waiting for {what}")
        time.sleep(0.02)


def finished(out: Path) -> set[Path]:
    """The lane files of a run or sweep directory."""
    return set(out.rglob("lanes/*.parquet"))


def no_traceback(result) -> bool:
    return "Traceback" not in result.stdout + result.stderr


def start_cli(*args, **kwargs):
    return subprocess.Popen(
        [sys.executable, "-m", "terl.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def outputs(proc, timeout: float = 300) -> tuple[str, str]:
    """``proc.communicate()``, failing the test instead of hanging it when the process has not
    ended within ``timeout`` s: SIGABRT then makes it print every thread's Python stack
    (``PYTHONFAULTHANDLER``, conftest.py), which the failure shows (a stuck shutdown, D93)."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        stdout, stderr = proc.communicate()
        pytest.fail(f"{proc.args[3:]} had not ended after {timeout} s:\n{stdout}\n{stderr}")


@contextmanager
def mounted_tmpfs(path: Path, options: str):
    """A tmpfs mounted at ``path`` for the block (the tests run as root, as CI does); a
    machine where it cannot be mounted fails the test with the reason, never skips it."""
    path.mkdir()
    result = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True, text=True
    )
    if result.returncode != 0:
        pytest.fail(
            f"cannot mount a tmpfs ({options}) at {path}: {result.stderr.strip()} "
            f"(these tests need root: CAP_SYS_ADMIN)"
        )
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=True)


# --- 3. lane-file integrity ---------------------------------------------------------------


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def flip_a_bit(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))


@pytest.mark.slow
def test_damaged_lane_files_are_recomputed_on_resume(tiny_config, tmp_path):
    clean = run_experiment(tiny_config, tmp_path / "clean", workers=1, progress=False)
    out = tmp_path / "run"
    run_experiment(tiny_config, out, workers=1, progress=False)
    damaged = {
        (lane_path(out, "SIM", 0), truncate),
        (lane_path(out, "TERL", 1), flip_a_bit),
        (agent_path(out, "SIM", 1), flip_a_bit),
    }
    for path, damage in damaged:
        damage(path)
    for model, seed in (("SIM", 0), ("TERL", 1), ("SIM", 1)):
        with pytest.raises(CorruptLaneError, match=f"{model}__seed{seed}.* is damaged"):
            verify_lane(lane_path(out, model, seed))
    intact = lane_path(out, "TERL", 0)
    stamp = intact.stat().st_mtime_ns
    with pytest.warns(UserWarning) as caught:
        again = run_experiment(tiny_config, out, workers=1, progress=False)
    named = " ".join(str(w.message) for w in caught)
    assert all(path.name in named for path, _ in damaged) and "Recomputing" in named
    assert tables_equal(again, clean) and intact.stat().st_mtime_ns == stamp
    assert all(verify_lane(lane_path(out, m, s)) for m in ("SIM", "TERL") for s in (0, 1))


@pytest.mark.slow
def test_report_names_a_damaged_lane_file_and_the_fix(tiny_config, tmp_path):
    run_experiment(tiny_config, tmp_path, workers=1, progress=False)
    truncate(lane_path(tmp_path, "TERL", 0))
    result = cli("report", str(tmp_path))
    assert result.returncode == 2 and no_traceback(result), result.stderr
    assert "TERL__seed0.parquet is damaged" in result.stderr
    assert "resuming recomputes damaged lanes" in result.stderr


def test_lane_files_without_checksums_are_read_with_a_warning(tiny_config, tmp_path):
    """Docs/faults.md's decision: a lane written before checksums (no .sha256) is accepted
    if it reads as a lane's Parquet file, with a warning; one that does not is damaged."""
    clean = run_experiment(tiny_config, tmp_path, workers=1, progress=False)
    for model in ("SIM", "TERL"):
        checksum_path(lane_path(tmp_path, model, 0)).unlink()
    with pytest.warns(UserWarning, match="2 lane file.*no checksum"):
        assert tables_equal(load_results(tmp_path), clean)
    truncate(lane_path(tmp_path, "SIM", 0))
    with pytest.raises(CorruptLaneError, match="SIM__seed0.parquet is damaged: it cannot be read"):
        load_results(tmp_path)


# --- 4. one writer per directory ---------------------------------------------------------


@pytest.mark.slow
def test_a_second_writer_is_refused_and_a_killed_holder_leaves_no_lock(tmp_path):
    out = tmp_path / "run"
    first = start_cli(*ARGS, "--out", str(out))
    lock = out / ".terl.lock"
    wait_for(lambda: lock.exists() and f"pid {first.pid}" in lock.read_text(), "the lock")
    first.send_signal(signal.SIGSTOP)  # holds the lock, does nothing: no race with its end
    try:
        second = cli(*ARGS, "--out", str(out))
        assert second.returncode == 2 and no_traceback(second), second.stderr
        assert (
            f"in use by another terl process (pid {first.pid} on host "
            f"{socket.gethostname()}" in second.stderr
        )
        sweep = make_sweep("same", grid=("agent.zeta=3",), seeds=(0,))
        with pytest.raises(DirectoryInUseError, match=f"pid {first.pid} on host"):
            run_sweeps([(sweep, out)], workers=1, progress=False)
    finally:
        first.kill()  # kill -9: the operating system releases its lock
        first.communicate()
    third = cli(*ARGS, "--out", str(out))
    assert third.returncode == 0, third.stderr
    assert len(finished(out)) == 6


def test_the_lock_is_held_for_the_block_only(tmp_path):
    with directory_lock(tmp_path):
        with pytest.raises(DirectoryInUseError, match=f"pid {os.getpid()} on host"):
            with directory_lock(tmp_path):
                pass
    with directory_lock(tmp_path):
        pass


# --- 5. full disk, read-only output ------------------------------------------------------


def fill(disk: Path) -> None:
    """Write into ``disk`` until it is full."""
    try:
        with open(disk / "filler", "wb") as handle:
            while True:
                handle.write(b"\0" * 65536)
                handle.flush()
    except OSError as err:
        assert err.errno == errno.ENOSPC, err


@pytest.mark.slow
def test_a_full_disk_stops_the_run_keeping_finished_lanes_and_no_partial_file(tmp_path):
    with mounted_tmpfs(tmp_path / "disk", "size=3m") as disk:
        out = disk / "run"
        proc = start_cli(*ARGS, "--out", str(out))
        wait_for(lambda: finished(out), "a first lane")
        fill(disk)
        stdout, stderr = outputs(proc)
        assert proc.returncode == 1 and "Traceback" not in stdout + stderr, stderr
        assert (
            "No space left on device" in stderr
            and "resume with the same command: terl run same" in stderr
        )
        kept = finished(out)
        assert 1 <= len(kept) < 6
        assert all(map(verify_lane, kept))
        assert not list(out.rglob(TEMPORARY)), list(out.rglob(TEMPORARY))
        (disk / "filler").unlink()
        resumed = cli(*ARGS, "--out", str(out))
        assert resumed.returncode == 0, resumed.stderr
        config = Config.from_toml(out / "config.toml")
        clean = run_experiment(config, tmp_path / "clean", workers=1, progress=False)
        assert tables_equal(load_results(out), clean)


@pytest.mark.slow
def test_a_read_only_output_is_refused_before_any_work(tiny_config, tmp_path, monkeypatch):
    with mounted_tmpfs(tmp_path / "ro", "ro,size=1m") as read_only:
        result = cli(*ARGS, "--out", str(read_only))
        assert result.returncode == 2 and no_traceback(result), result.stderr
        assert f"cannot write to '{read_only}': Read-only file system" in result.stderr
        monkeypatch.setattr(runner, "_run_and_store", lambda *a, **k: pytest.fail("a lane ran"))
        for out in (read_only, read_only / "run"):
            with pytest.raises(NotWritableError, match=f"'{out}': Read-only file system"):
                run_experiment(tiny_config, out, workers=1, progress=False)
        with pytest.raises(NotWritableError, match="Read-only file system"):
            run_sweeps(
                [(make_sweep("same", grid=("agent.zeta=3",), seeds=(0,)), read_only)],
                workers=1,
                progress=False,
            )


# --- 6. signals ---------------------------------------------------------------------------


def resume_line(stderr: str) -> list[str]:
    """The arguments of the resume command the interrupted run printed."""
    line = next(line for line in stderr.splitlines() if "to resume, run the same command:" in line)
    command = shlex.split(line.split("to resume, run the same command:", 1)[1])
    assert command[0] == "terl"
    return command[1:]


@pytest.mark.slow
def test_sigint_and_sigterm_stop_cleanly_and_say_how_to_resume(tmp_path):
    out = tmp_path / "run"
    for signum, status, workers in ((signal.SIGTERM, 143, "2"), (signal.SIGINT, 130, "1")):
        args = [*ARGS, "--workers", workers, "--out", str(out)]  # a process pool, in-process
        before = finished(out) if out.exists() else set()
        proc = start_cli(*args)
        wait_for(lambda before=before: len(finished(out)) > len(before), "one more lane")
        proc.send_signal(signum)
        stdout, stderr = outputs(proc)
        assert proc.returncode == status and "Traceback" not in stdout + stderr, stderr
        assert resume_line(stderr) == args
        kept = finished(out)
        assert len(before) < len(kept) < 6
        assert all(map(verify_lane, kept))
    resumed = cli(*resume_line(stderr))
    assert resumed.returncode == 0, resumed.stderr
    clean = run_experiment(
        Config.from_toml(out / "config.toml"), tmp_path / "clean", workers=1, progress=False
    )
    assert tables_equal(load_results(out), clean)


def test_a_signal_during_a_pools_bookkeeping_stops_it_where_the_loop_checks():  # D93
    import threading

    assert threading.current_thread() is threading.main_thread()  # else the signal kills us
    reached = []
    with runner.stop_on_signals():
        with pytest.raises(runner.Interrupted) as err:
            with runner.signals_deferred() as check:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)  # the handler has run: the signal is noted, not raised
                reached.append(True)
                check()
        assert reached and err.value.exit_status == 143
        with pytest.raises(runner.Interrupted) as err:  # noted after the last check
            with runner.signals_deferred():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
        assert err.value.exit_status == 130
        with pytest.raises(runner.Interrupted):  # outside the block, raised at once again
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)


def test_a_lane_in_the_process_stops_after_its_block_and_sb3s_at_once(monkeypatch):  # D93
    import threading
    from types import SimpleNamespace

    assert threading.current_thread() is threading.main_thread()  # else the signal kills us
    steps = []

    def lane(config, model, seed, run_dir, advance):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        steps.append("the block went on")
        advance(50)  # the end of a block of trials
        steps.append("the next block")

    monkeypatch.setattr(runner, "_run_and_store", lane)
    job, bar = SimpleNamespace(config=None, run_dir=None), SimpleNamespace(advance=print)
    for model, expected in (("TERL", ["the block went on"]), ("SAC-FT", [])):
        steps.clear()
        with runner.stop_on_signals(), pytest.raises(runner.Interrupted):
            runner._run_in_process(job, model, 0, bar, None, pytest.fail, pytest.fail)
        assert steps == expected, model


# --- 7. hostile inputs --------------------------------------------------------------------


@pytest.mark.parametrize(
    "override,field",
    [
        ("agent.n_experts=10000000", "agent.n_experts = 10000000"),
        ("features.grid_size=100000", "features.grid_size = 100000"),
        (
            "experiment.trials_per_task=[1000000000000, 1]",
            "experiment.trials_per_task = [1000000000000, 1]",
        ),
    ],
)
def test_configs_that_would_exhaust_memory_are_refused_before_any_work(
    override, field, tmp_path, monkeypatch
):
    config = make_config("similar", seeds=[0], models=["SIM", "TERL"], overrides=[override])
    monkeypatch.setattr(runner, "_run_and_store", lambda *a, **k: pytest.fail("a lane ran"))
    with pytest.raises(
        ConfigError,
        match=r"lane of this config needs about .* of memory, more "
        r"than the limit of .*half this machine's memory",
    ) as err:
        run_experiment(config, tmp_path / "run", workers=1, progress=False)
    assert field in str(err.value) and "TERL_MEMORY_LIMIT" in str(err.value)
    assert not (tmp_path / "run").exists()


def test_the_memory_limit_can_be_set(tiny_config, tmp_path, monkeypatch):
    monkeypatch.setenv("TERL_MEMORY_LIMIT", "1K")
    with pytest.raises(ConfigError, match=r"more than the limit of 1 KB \(TERL_MEMORY_LIMIT=1K\)"):
        run_experiment(tiny_config, tmp_path, workers=1, progress=False)
    monkeypatch.setenv("TERL_MEMORY_LIMIT", "plenty")
    with pytest.raises(ConfigError, match="TERL_MEMORY_LIMIT = 'plenty' is not allowed"):
        run_experiment(tiny_config, tmp_path, workers=1, progress=False)


@pytest.mark.slow
def test_the_cli_refuses_an_oversized_config_without_a_traceback(tmp_path):
    result = cli(
        "run",
        "similar",
        "--set",
        "agent.n_experts=10000000",
        "--no-progress",
        "--out",
        str(tmp_path / "run"),
    )
    assert result.returncode == 2 and no_traceback(result), result.stderr
    assert "agent.n_experts = 10000000" in result.stderr and "TERL_MEMORY_LIMIT" in result.stderr


@pytest.mark.parametrize("name", ["../escape", "/etc/passwd", "a/b", "..", "a\0b", ""])
def test_names_used_as_path_parts_cannot_leave_the_output_directory(name, tmp_path):
    grid = tmp_path / "grid.toml"
    grid.write_text(f"[variants.{json.dumps(name)}]\nagent.zeta = 3\n")
    with pytest.raises(ConfigError, match="variant name .* is not allowed: use letters"):
        make_sweep("similar", grid_file=grid)
    with pytest.raises(ConfigError, match="target name .* is not allowed: use letters"):
        Config.from_dict({"targets": {name: [0.4, 0.2]}})
    with pytest.raises(ConfigError, match="experiment.tasks = .* is not allowed"):
        Config.from_dict(
            {
                "experiment": {"plant": "gym", "tasks": [name], "trials_per_task": [1]},
                "gym": {"env_id": "Pendulum-v1"},
            }
        )
    with pytest.raises(ConfigError, match="experiment.name = .* is not allowed"):
        Config.from_dict({"experiment": {"name": name}})


class _Payload:
    """Unpickling it would create ``marker``: the code a crafted agent file could run."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def test_agent_files_with_object_arrays_are_refused_without_running_them(tiny_config, tmp_path):
    small = make_config(
        "similar", seeds=[0], models=["TERL"], overrides=["experiment.trials_per_task=[3, 3]"]
    )
    run_experiment(small, tmp_path, workers=1, progress=False)
    marker = tmp_path / "ran"
    crafted = np.empty(1, dtype=object)
    crafted[0] = _Payload(marker)
    np.savez(agent_path(tmp_path, "TERL", 0), W_A=crafted)
    with pytest.raises(AgentFileError, match="not an agent file written by terl.*Object arrays"):
        Lane.trained(small, tmp_path, "TERL", 0)
    with pytest.raises(AgentFileError, match="never loads pickled data"):
        TERL.from_run(tmp_path, "TERL", 0)
    path = tmp_path / "crafted.npz"
    np.savez(path, meta=crafted)
    with pytest.raises(AgentFileError, match="Object arrays cannot be loaded"):
        TERL.load(path)
    assert not marker.exists()


# --- 1, 2. a Ray cluster of two nodes: a node lost, the driver killed ---------------------


_GIVEN_PORTS: set[int] = set()


def free_port(host: str) -> int:
    """A port free on ``host`` now and not given before by this function: the kernel hands a
    closed socket's port out again, and Ray refuses to start a node two of whose components
    got the same one (the head of a fresh-clone CI run did: its metrics export and its
    dashboard agent)."""
    while True:
        with socket.socket() as s:
            s.bind((host, 0))
            port = s.getsockname()[1]
        if port not in _GIVEN_PORTS:
            _GIVEN_PORTS.add(port)
            return port


def ray_node(host: str, env: dict, role: list[str], log: Path):
    """``ray start --block`` of one node on ``host`` (its own process group), its output
    in ``log``."""
    ports = [
        f"--{name}={free_port(host)}"
        for name in (
            "node-manager-port",
            "object-manager-port",
            "metrics-export-port",
            "dashboard-agent-listen-port",
            "dashboard-agent-grpc-port",
            "runtime-env-agent-port",
        )
    ]
    return subprocess.Popen(
        [
            str(RAY),
            "start",
            "--block",
            f"--node-ip-address={host}",
            "--num-cpus=1",
            "--disable-usage-stats",
            *role,
            *ports,
        ],
        env=env,
        start_new_session=True,
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
    )


RAY_HEAD, RAY_NODE = "127.0.0.1", "127.0.0.2"
SWEEP = [
    "sweep",
    "similar",
    "--grid",
    "agent.zeta=3,6",
    "--seeds",
    "2",
    "--models",
    "TERL,EXP",
    "--trials-per-task",
    "150",
    "--set",
    "experiment.forgetting_trials=2",
    "--no-progress",
]


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory):
    """A head (127.0.0.1) and a second node (127.0.0.2), one CPU each, with token
    authentication: {address, env, node (the second node's process)}."""
    port, logs = free_port(RAY_HEAD), tmp_path_factory.mktemp("ray-logs")
    # Ray's temp dir, short: the second node puts its sockets there too, and an AF_UNIX path
    # must fit in 107 bytes (pytest's temp dirs under xdist, popen-gwN/..., do not)
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")
    env = {
        **os.environ,
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_AUTH_MODE": "token",
        "RAY_AUTH_TOKEN": secrets.token_hex(32),
        "RAY_health_check_period_ms": "1000",
        "RAY_health_check_failure_threshold": "3",
    }
    head = ray_node(
        RAY_HEAD,
        env,
        [
            "--head",
            f"--port={port}",
            "--include-dashboard=false",
            f"--temp-dir={temp}",
        ],
        logs / "head.log",
    )
    node = ray_node(RAY_NODE, env, [f"--address={RAY_HEAD}:{port}"], logs / "node.log")
    address = f"{RAY_HEAD}:{port}"
    alive = (
        f"import ray, time\nray.init(address={address!r}, logging_level='ERROR')\n"
        "while sum(n['Alive'] for n in ray.nodes()) < 2: time.sleep(0.2)\n"
    )
    try:
        waiter = subprocess.Popen([sys.executable, "-c", alive], env=env)
        deadline = time.monotonic() + 180
        while waiter.poll() is None and time.monotonic() < deadline:
            if head.poll() is not None or node.poll() is not None:  # a node gave up: say why
                break
            time.sleep(0.2)
        if waiter.poll() != 0:
            waiter.kill()
            waiter.wait()
            tails = {
                f"{name} ({process.poll()=})": (logs / f"{name}.log").read_text()[-2000:]
                for name, process in (("head", head), ("node", node))
            }
            pytest.fail(f"the two-node Ray cluster did not come up: {tails}")
        yield {"address": address, "env": env, "node": node, "nodes": (head.pid, node.pid)}
    finally:
        for process in (node, head):
            kill_tree(process.pid)
            process.wait()
        shutil.rmtree(temp, ignore_errors=True)


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """{(variant, model, seed): table} of SWEEP run by the local executor."""
    sweep = make_sweep(
        "similar",
        grid=("agent.zeta=3,6",),
        seeds=(0, 1),
        models=("TERL", "EXP"),
        trials_per_task=150,
        overrides=("experiment.forgetting_trials=2",),
    )
    out = tmp_path_factory.mktemp("local")
    run_sweeps([(sweep, out)], workers=1, progress=False, summary=False)
    return sweep, lanes(out, sweep)


def process_tree(root: int) -> set[int]:
    """``root`` and its descendants (Ray's workers start their own sessions, so a node's
    processes are its ``ray start``'s tree, not its process group)."""
    parents = {}
    for entry in Path("/proc").iterdir():
        try:
            parents[int(entry.name)] = int(
                (entry / "stat").read_text().rsplit(")", 1)[1].split()[1]
            )
        except (OSError, ValueError, IndexError):
            continue
    tree, grown = {root}, True
    while grown:
        children = {pid for pid, parent in parents.items() if parent in tree} - tree
        tree, grown = tree | children, bool(children)
    return tree


def kill_tree(root: int) -> None:
    for pid in process_tree(root):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def lane_tasks(*roots: int) -> list[int]:
    """Pids of the Ray workers running a lane (process title ``ray::_lane_job``) among the
    processes of the nodes started by ``roots``."""
    found = []
    for pid in set().union(*map(process_tree, roots)):
        try:
            if Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::_lane_job"):
                found.append(pid)
        except OSError:
            continue
    return found


def assert_same_lanes(out: Path, local_sweep) -> None:
    sweep, expected = local_sweep
    got = lanes(out, sweep)
    assert set(got) == set(expected) and len(finished(out)) == len(expected) == 8
    for key, table in expected.items():
        assert tables_equal(got[key], table), key
    for variant in sweep.variants:  # each lane recorded once
        done = json.loads((out / "variants" / variant.name / "run.json").read_text())["lanes_done"]
        assert len(done) == len(set(done)) == 4


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray at a time on this machine; one cluster for both
def test_killing_the_ray_driver_resumes_only_the_missing_lanes(ray_cluster, local_sweep, tmp_path):
    out = tmp_path / "sweep"
    args = [*SWEEP, "--executor", "ray", "--address", ray_cluster["address"], "--out", str(out)]
    driver = start_cli(*args, env=ray_cluster["env"], start_new_session=True)
    wait_for(lambda: finished(out), "a first lane")
    os.killpg(driver.pid, signal.SIGKILL)  # the driver's whole process group, kill -9
    driver.communicate()
    wait_for(lambda: not lane_tasks(*ray_cluster["nodes"]), "Ray to stop the dead driver's lanes")
    kept = {p: p.stat().st_mtime_ns for p in out.rglob("lanes/*.parquet")}
    assert 1 <= len(kept) < 8
    again = subprocess.run(
        [sys.executable, "-m", "terl.cli", *args],
        env=ray_cluster["env"],
        capture_output=True,
        text=True,
    )
    assert again.returncode == 0, again.stderr
    assert all(p.stat().st_mtime_ns == stamp for p, stamp in kept.items())  # not run again
    assert_same_lanes(out, local_sweep)


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray at a time on this machine; one cluster for both
def test_a_lost_ray_node_loses_no_lane(ray_cluster, local_sweep, tmp_path):
    out = tmp_path / "sweep"
    node = ray_cluster["node"]
    driver = start_cli(
        *SWEEP,
        "--executor",
        "ray",
        "--address",
        ray_cluster["address"],
        "--out",
        str(out),
        env=ray_cluster["env"],
    )
    wait_for(lambda: lane_tasks(node.pid), "a lane running on the second node")
    kill_tree(node.pid)  # every process of the second node, kill -9
    node.wait()
    _stdout, stderr = outputs(driver)
    assert driver.returncode == 0, stderr
    assert_same_lanes(out, local_sweep)


@pytest.mark.slow
def test_inspect_refuses_an_escaping_task_and_a_damaged_lane(tiny_config, tmp_path):
    run_experiment(tiny_config, tmp_path, workers=1, progress=False)
    escaping = cli("inspect", str(tmp_path), "--task", "../../escape")
    assert escaping.returncode == 2 and "--task '../../escape' is not allowed" in escaping.stderr
    flip_a_bit(lane_path(tmp_path, "TERL", 0))
    with pytest.raises(CorruptLaneError, match="TERL__seed0.parquet is damaged"):
        load_history(tmp_path, "TERL", 0, "C")


def test_the_git_revision_takes_no_lock_in_the_users_checkout(monkeypatch):
    # git status refreshes the index under .git/index.lock unless told not to; killed there
    # (its timeout, or the run killed) it leaves the lock and the user's next git add fails
    import terl.experiments.store as store

    calls, real = [], subprocess.run

    def spy(args, **kwargs):
        calls.append((args, kwargs.get("env") or os.environ))
        return real(args, **kwargs)

    monkeypatch.setattr(store.subprocess, "run", spy)
    store.git_revision.cache_clear()  # read once per process: read it again here
    revision = store.git_revision()
    expected = ["rev-parse"] if revision == "unknown" else ["rev-parse", "status"]  # no checkout
    assert [args[1] for args, _ in calls] == expected
    assert all(env.get("GIT_OPTIONAL_LOCKS") == "0" for _, env in calls)
