"""The results store: one Parquet file per lane, with the run's metadata beside it.

Layout of a run directory::

    config.toml            the full config; `terl run --config config.toml` reruns it
    run.json               config, seeds, package version, git revision(s), source hash(es)
                           (terl._source.source_hash), times, lanes done
                           (with the wall seconds of each lane run in this session,
                           its earlier runs' included when it resumed a checkpoint)
    lanes/MODEL__seedN.parquet   per-trial records of one lane (schema below)
    lanes/MODEL__seedN.agent.npz the lane's final agent parameters (AgentState fields)
    lanes/MODEL__seedN.sha256    the sha256 of both, as `sha256sum` writes them
    lanes/MODEL__seedN.checkpoint.npz   a running lane's state (LaneCheckpoint, D98);
                           removed once the lane is stored
    .terl.lock             the directory's write lock (its holder's pid and host)
    summary.csv, *.png     written by `terl report`

Every file appears only complete (:func:`atomic_write`: a temporary name, fsync, an
atomic rename; the temporary file is removed if writing fails), so a half-written
file is never taken for a finished lane.  A lane is finished when its Parquet file
exists; it is written last, after its agent file and checksums, and resume and
:func:`load_results` check it against them (:func:`verify_lane`; docs/faults.md).
One process at a time writes a run directory (:func:`directory_lock`).
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import functools
import hashlib
import io
import json
import os
import platform
import socket
import subprocess
import time
import warnings
import zipfile
from contextlib import contextmanager
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .._source import source_hash
from .._version import __version__
from ..config import Config, ConfigError
from ..seeding import generator_states

#: Per-trial columns of every lane file.
SCHEMA = pa.schema(
    [
        pa.field(
            "experiment", pa.string(), metadata={"doc": "experiment name (same, similar, ...)"}
        ),
        pa.field("preset", pa.string(), metadata={"doc": "agent preset (reproduce, paper)"}),
        pa.field("model", pa.string(), metadata={"doc": "SIM, EXP, TERL or TERLs"}),
        pa.field("seed", pa.int64(), metadata={"doc": "lane seed"}),
        pa.field(
            "phase",
            pa.string(),
            metadata={
                "doc": "learn, or the forgetting test's "
                "before (task just learned) / after (earlier task)"
            },
        ),
        pa.field(
            "block",
            pa.int64(),
            metadata={
                "doc": "position in experiment.tasks of the learning "
                "block (learn) or of the block just finished (tests)"
            },
        ),
        pa.field("task", pa.string(), metadata={"doc": "task (target) name"}),
        pa.field("trial", pa.int64(), metadata={"doc": "trial index within its block and phase"}),
        pa.field(
            "steps", pa.int64(), metadata={"doc": "reaching time in steps (timeout on failure)"}
        ),
        pa.field(
            "reward",
            pa.float64(),
            metadata={"doc": "sum of rewards in the trial (planar: 1 or 0; iCub: 1, -0.5 or 0)"},
        ),
        pa.field(
            "outcome",
            pa.string(),
            metadata={"doc": "target or timeout (iCub also: obstacle, other = the other target)"},
        ),
        pa.field(
            "actor_prior",
            pa.list_(pa.float64()),
            metadata={"doc": "actor priors g^AG of the trial's task at trial end (eq. 3)"},
        ),
        pa.field(
            "critic_prior",
            pa.list_(pa.float64()),
            metadata={"doc": "critic priors g^CG of the trial's task at trial end (eq. 9)"},
        ),
        pa.field(
            "actor_frozen",
            pa.list_(pa.bool_()),
            metadata={
                "doc": "actor experts frozen during the trial (Sec. 2.3.7; "
                "freeze_scope 'current_task': at its last step)"
            },
        ),
        pa.field(
            "critic_frozen",
            pa.list_(pa.bool_()),
            metadata={"doc": "critic experts frozen during the trial"},
        ),
        pa.field(
            "actor_learning",
            pa.list_(pa.float64()),
            metadata={
                "doc": "actor learning responsibilities g^L at the trial's last learning "
                "step (eq. 17; SIM/EXP: their expert's share); stale in frozen trials"
            },
        ),
        pa.field(
            "critic_learning",
            pa.list_(pa.float64()),
            metadata={"doc": "critic learning responsibilities g^LCG at the last learning step"},
        ),
        pa.field(
            "copied",
            pa.list_(pa.int64()),
            metadata={
                "doc": "copies made at the trial's end (agent.recruit_copy, decision "
                "37): [actor source, actor copy, critic source, critic copy], -1 = none"
            },
        ),
    ]
)
#: the per-expert list columns (one value per expert)
PER_EXPERT = (
    "actor_prior",
    "critic_prior",
    "actor_frozen",
    "critic_frozen",
    "actor_learning",
    "critic_learning",
)


def lane_table(config: Config, model: str, seed: int, columns: dict) -> pa.Table:
    n = len(columns["steps"])
    data = {
        "experiment": [config.experiment.name] * n,
        "preset": [config.preset] * n,
        "model": [model] * n,
        "seed": [seed] * n,
        **columns,
    }
    for key in (*PER_EXPERT, "copied"):
        data[key] = [row.tolist() for row in data[key]]
    return pa.Table.from_pydict(data, schema=SCHEMA)


def lane_path(run_dir: Path, model: str, seed: int) -> Path:
    return Path(run_dir) / "lanes" / f"{model}__seed{seed}.parquet"


def agent_path(run_dir: Path, model: str, seed: int) -> Path:
    return Path(run_dir) / "lanes" / f"{model}__seed{seed}.agent.npz"


def checksum_path(lane_file: Path) -> Path:
    """``lanes/MODEL__seedN.sha256`` beside ``lanes/MODEL__seedN.parquet``."""
    return Path(lane_file).with_suffix(".sha256")


#: the names of every temporary file of :func:`atomic_write` (``.NAME.PID.tmp``)
TEMPORARY = ".*.tmp*"


class StorageError(RuntimeError):
    """A file of the store could not be written (disk full, read-only, quota, I/O error);
    the message names the file and the system's reason.  Files written before are intact."""


class CorruptLaneError(ConfigError):
    """A finished lane's file is not what was written (truncated, altered, unreadable)."""


class AgentFileError(ValueError):
    """A file that is not an agent file terl wrote (object arrays, not an .npz)."""


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all: a temporary file beside it, fsync,
    an atomic rename.  If writing fails the temporary file is removed and a
    :class:`StorageError` names ``path``; an older ``path`` is left as it was."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise StorageError(f"cannot write {path}: {err.strerror or err}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def parquet_bytes(table: pa.Table) -> bytes:
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def npz_bytes(arrays: dict) -> bytes:
    """``arrays`` as the bytes of an ``.npz`` file (``numpy.savez``): agent files, checkpoints."""
    import numpy as np

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def write_finished_lane(run_dir: Path, model: str, seed: int, table: pa.Table, agent) -> None:
    """Store a finished lane: its agent file (``numpy.savez``, one array per AgentState
    field), the sha256 of both files, then its Parquet file, which marks it finished."""
    lane_file, agent_file = lane_path(run_dir, model, seed), agent_path(run_dir, model, seed)
    agent_data, lane_data = npz_bytes(agent._asdict()), parquet_bytes(table)
    lane_file.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(agent_file, agent_data)
    atomic_write(
        checksum_path(lane_file),
        "".join(
            f"{_sha256(data)}  {path.name}\n"
            for data, path in ((lane_data, lane_file), (agent_data, agent_file))
        ).encode(),
    )
    atomic_write(lane_file, lane_data)


#: the most seconds of a running lane's work an interruption may lose: a lane writes its
#: checkpoint at the first chunk boundary this long after its last one (D98)
CHECKPOINT_SECONDS = 300.0


def checkpoint_path(run_dir: Path, model: str, seed: int) -> Path:
    return Path(run_dir) / "lanes" / f"{model}__seed{seed}.checkpoint.npz"


class LaneCheckpoint:
    """A running lane's state on disk (D98): its records so far, its place in the protocol
    and the lane's own state (``lane.checkpoint()``: parameters, buffers, generators),
    written whole (:func:`atomic_write`) at a chunk boundary once ``every`` seconds
    (default :data:`CHECKPOINT_SECONDS`) have passed since the last write, read back when
    the lane runs again, removed when the lane is stored.  It also keeps the lane's clock:
    the seconds of earlier runs plus this one's.

    The file is an ``.npz`` of numeric and text arrays with the rest as JSON text, read
    without pickle (:func:`read_npz`), like the agent files.  One that cannot be read, or
    was written for another config, model or seed, is ignored with a warning (the lane
    starts afresh and overwrites it)."""

    def __init__(
        self, path: Path, config: Config, model: str, seed: int, every: float | None = None
    ):
        self.path = Path(path)
        self.every = CHECKPOINT_SECONDS if every is None else every
        # as JSON gives it back (tuples as lists), so that a saved identity compares equal
        self.identity = json.loads(
            json.dumps({"config": config.to_dict(), "model": model, "seed": seed})
        )
        self.earlier_seconds = 0.0
        self.started = self.last_written = time.perf_counter()

    def seconds(self) -> float:
        """The lane's wall seconds: earlier runs' (from the checkpoint) and this run's."""
        return self.earlier_seconds + time.perf_counter() - self.started

    def load(self) -> dict | None:
        """The saved ``{"position", "columns", "test_generators", "lane"}`` (``lane``: the
        ``(arrays, meta)`` that ``lane.checkpoint()`` gave), or None."""
        if not self.path.exists():
            return None
        try:
            arrays = read_npz(self.path)
            meta = json.loads(str(arrays.pop("meta")))
        except (AgentFileError, KeyError, ValueError, OSError) as err:
            why = f"it cannot be read ({err})"
        else:
            if meta.get("identity") == self.identity:
                self.earlier_seconds = meta["seconds"]
                return {
                    "position": tuple(meta["position"]),
                    "columns": {
                        key[len("column.") :]: _column_values(value)
                        for key, value in arrays.items()
                        if key.startswith("column.")
                    },
                    "test_generators": meta["test_generators"],
                    "lane": (
                        {k[len("lane.") :]: v for k, v in arrays.items() if k.startswith("lane.")},
                        meta["lane"],
                    ),
                }
            why = "it was written for another config, model or seed"
        warnings.warn(f"the checkpoint {self.path} is ignored: {why}", stacklevel=2)
        return None

    def offer(self, lane, position: tuple[int, int], columns: dict, generators) -> None:
        """Write the checkpoint if ``every`` seconds have passed since the last one."""
        if time.perf_counter() - self.last_written >= self.every:
            self.write(lane, position, columns, generators)

    def write(self, lane, position: tuple[int, int], columns: dict, generators) -> None:
        """Write the lane's state, its ``columns`` so far, its ``position`` (segment, trial)
        in the protocol and the ``generators`` of the test it is in (or None)."""
        import numpy as np

        arrays, lane_meta = lane.checkpoint()
        meta = {
            "identity": self.identity,
            "position": list(position),
            "seconds": self.seconds(),
            "source_hash": source_hash(),
            "test_generators": None if generators is None else generator_states(generators),
            "lane": lane_meta,
        }
        data = {f"lane.{key}": value for key, value in arrays.items()}
        data.update({f"column.{key}": np.array(value) for key, value in columns.items()})
        data["meta"] = np.array(json.dumps(meta))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(self.path, npz_bytes(data))
        self.last_written = time.perf_counter()

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def _column_values(array) -> list:
    """A saved column as the lane collects it: Python values, or one array per trial."""
    return list(array) if array.ndim > 1 else array.tolist()


def verify_lane(lane_file: Path) -> bool:
    """Check a finished lane's files against the sha256 recorded when they were written
    (:class:`CorruptLaneError` names the damaged file and the fix).  A lane file without
    checksums (written before they existed) is accepted if it reads as a lane (the
    schema's Parquet file): returns False for it, True for a checked lane."""
    lane_file = Path(lane_file)
    sums = checksum_path(lane_file)
    if not sums.exists():
        _read_lane(lane_file)
        return False
    for line in sums.read_bytes().decode(errors="replace").splitlines():
        digest, _, name = line.partition("  ")
        path = lane_file.parent / name
        if not name or name != path.name:  # a damaged checksum file
            raise _damaged(sums, f"its line {line!r} is not 'SHA256  FILE'")
        if not path.exists():
            raise _damaged(path, "it is missing")
        if _sha256(path.read_bytes()) != digest:
            raise _damaged(
                path,
                f"its sha256 differs from the one recorded in {sums.name} "
                f"when it was written (truncated or altered)",
            )
    return True


def _damaged(path: Path, reason: str) -> CorruptLaneError:
    run_dir = path.parent.parent
    return CorruptLaneError(
        f"lane file {path} is damaged: {reason}. Rerun the command that wrote it (e.g. "
        f"`terl run --config {run_dir / 'config.toml'} --out {run_dir}`, or the same "
        f"`terl sweep`): resuming recomputes damaged lanes"
    )


def _read_lane(lane_file: Path) -> pa.Table:
    try:
        return pq.read_table(lane_file, schema=SCHEMA)
    except (pa.ArrowInvalid, OSError) as err:
        raise _damaged(lane_file, f"it cannot be read as a lane's Parquet file ({err})") from None


def unchecked_lanes_warning(run_dir: Path, count: int) -> None:
    """Docs/faults.md's decision on lane files written before checksums: used, with this
    warning."""
    if count:
        warnings.warn(
            f"{count} lane file(s) of {str(run_dir)!r} have no checksum (written "
            f"before terl recorded them): they are checked only by reading them as "
            f"Parquet",
            stacklevel=3,
        )


def read_npz(path) -> dict:
    """The arrays of an ``.npz`` file, loaded without pickle (``allow_pickle=False``): a
    file with object arrays, which only pickle loads (and which could run code), or that
    is no ``.npz`` at all, is refused with :class:`AgentFileError`."""
    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except (ValueError, EOFError, zipfile.BadZipFile) as err:
        raise AgentFileError(
            f"{path} is not an agent file written by terl: {err} (terl "
            f"writes numeric arrays only and never loads pickled data)"
        ) from None


def load_agent(run_dir: Path, model: str, seed: int) -> dict:
    """The saved final parameters of a lane, {field: array}."""
    return read_npz(agent_path(run_dir, model, seed))


def load_agent_into(state, run_dir: Path, model: str, seed: int) -> None:
    """Overwrite ``state`` (an :class:`terl.kernel.equations.AgentState`) with a lane's saved final
    parameters; a shape that the config does not give is refused."""
    from ..kernel.models import adopt_saved, renamed_saved

    for name, value in renamed_saved(load_agent(run_dir, model, seed)).items():
        target = getattr(state, name)
        value = adopt_saved(name, value, target.shape)
        if target.shape != value.shape:
            raise ValueError(
                f"{run_dir}: the saved {name} of {model} seed {seed} has shape "
                f"{value.shape}, the run's config gives {target.shape}"
            )
        target[...] = value


def load_results(run_dir: str | Path) -> pa.Table:
    """All finished lanes of a run directory as one table (sorted by model, seed), each
    checked first (:func:`verify_lane`)."""
    return load_runs([run_dir])


def load_runs(run_dirs) -> pa.Table:
    """The finished lanes of several run directories as one table, in :func:`load_results`'
    order (by lane file: model, then seed), each checked first; a lane that two of them
    hold is an error (:class:`ConfigError`), as is a directory without a finished lane."""
    files: dict[str, Path] = {}
    for run_dir in map(Path, run_dirs):
        lanes = (
            sorted((run_dir / "lanes").glob("*.parquet")) if (run_dir / "lanes").is_dir() else []
        )
        if not lanes:
            raise FileNotFoundError(
                f"{str(run_dir)!r} holds no finished lane "
                f"(expected files lanes/*.parquet written by `terl run`)"
            )
        for f in lanes:
            if f.name in files:
                raise ConfigError(
                    f"lane {f.stem} is in both {str(files[f.name].parent.parent)!r} and "
                    f"{str(run_dir)!r}: a report reads each lane from one run directory"
                )
            files[f.name] = f
        unchecked_lanes_warning(run_dir, sum(not verify_lane(f) for f in lanes))
    return pa.concat_tables([_read_lane(files[name]) for name in sorted(files)])


class DirectoryInUseError(ConfigError):
    """Another process holds a directory's write lock."""


class NotWritableError(ConfigError):
    """An output directory that cannot be written (read-only, full, no permission)."""


#: the lock file of a run or sweep directory
LOCK_FILE = ".terl.lock"


@contextmanager
def directory_lock(directory: Path):
    """Hold ``directory``'s write lock (``flock`` on ``.terl.lock``, which names the holder's
    pid and host) while the block runs; a second holder is refused with
    :class:`DirectoryInUseError`.  The operating system releases the lock when its holder
    ends, killed or not, so no crash leaves it stuck.  Creating the lock is the first
    write into the directory: a read-only or full one is refused here
    (:class:`NotWritableError`), before any work."""
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd = os.open(directory / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise NotWritableError(
            f"cannot write to {str(directory)!r}: {err.strerror}; choose a writable --out"
        ) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "starting"
            raise DirectoryInUseError(
                f"{str(directory)!r} is in use by another terl process ({holder}): one "
                f"process at a time writes a directory. Wait for it to end (its finished "
                f"lanes are kept; rerunning then resumes), or choose another --out"
            ) from None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(
                fd, f"pid {os.getpid()} on host {socket.gethostname()}, since {now()}\n".encode(), 0
            )
        except OSError as err:
            raise NotWritableError(
                f"cannot write to {str(directory)!r}: {err.strerror}; choose a writable --out"
            ) from None
        yield
    finally:
        os.close(fd)


def remove_temporaries(directory: Path) -> None:
    """Remove what an interrupted writer left in a run or sweep directory (temporary files
    of :func:`atomic_write`); called with the directory's lock held."""
    for folder in (directory, directory / "lanes"):
        for path in folder.glob(TEMPORARY):
            path.unlink(missing_ok=True)


@functools.cache
def git_revision() -> str:
    """The git revision of the package source (``+dirty`` if modified), or ``unknown``: read
    once per process, as :func:`terl._source.source_hash` (the code a process runs is the
    code it imported; ``run.json`` is rewritten after every lane).

    ``GIT_OPTIONAL_LOCKS=0``: ``git status`` would otherwise refresh the index under
    ``.git/index.lock``, and a status killed there (its timeout, or the run killed) left
    that lock in the user's checkout, refusing their next ``git add``."""
    here = Path(__file__).resolve().parent
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=here,
            env=env,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            env=env,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


class CodeChangedError(ConfigError):
    """A run directory was started by other code (a different source hash)."""


def prepare_run_dir(run_dir: Path, config: Config, allow_code_change: bool = False) -> None:
    """Create ``run_dir`` for ``config``, or check it holds the same config and code (resume).

    Resuming a run started with a different package source (``source_hash`` in
    ``run.json``; it sees uncommitted edits, which git revisions do not) is refused
    unless ``allow_code_change``: its finished lanes would mix two versions of the code.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    remove_temporaries(run_dir)
    saved = run_dir / "config.toml"
    if saved.exists():
        previous = Config.from_toml(saved)
        if previous.to_dict() != config.to_dict():
            raise ConfigError(
                f"{str(run_dir)!r} holds a run with a different config; resume it "
                f"with `--config {saved}` or choose another --out"
            )
        started_with = _recorded(run_dir, "source_hash")
        if started_with not in (None, source_hash()):
            if not allow_code_change:
                raise CodeChangedError(
                    f"{str(run_dir)!r} was started by terl source {started_with}, this is "
                    f"{source_hash()}: its finished lanes hold the older code's results. Choose "
                    f"another --out, or pass --allow-code-change to resume anyway"
                )
            warnings.warn(
                f"resuming {str(run_dir)!r}, started by terl source {started_with}, "
                f"with source {source_hash()} (--allow-code-change): lanes finished "
                f"before keep the results of the older code",
                stacklevel=2,
            )
    else:
        atomic_write(saved, config.to_toml().encode())


@functools.cache
def dependency_versions() -> dict[str, str]:
    """Python, the machine and the versions of what the results depend on (D77), for
    ``run.json``: read once per process (``importlib.metadata`` scans every installed
    distribution, ~10 ms a name here, and ``run.json`` is rewritten after every lane)."""
    from importlib.metadata import version

    import numba
    import numpy

    return {
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "pyarrow": pa.__version__,
        "machine": platform.machine(),
        **{name: version(name) for name in ("mujoco", "icub-models", "gymnasium")},  # D77
    }


def write_metadata(
    run_dir: Path,
    config: Config,
    started: str,
    finished: str | None,
    lanes_done: list[str],
    errors: list[str],
    workers: int,
    lane_seconds: dict | None = None,
) -> None:
    revision = git_revision()
    revisions = _recorded(run_dir, "git_revisions") or []
    revisions = revisions if revision in revisions else [*revisions, revision]
    hashes = _recorded(run_dir, "source_hashes") or []
    hashes = hashes if source_hash() in hashes else [*hashes, source_hash()]
    meta = {
        "config": config.to_dict(),
        "seeds": list(config.experiment.seeds),
        "models": list(config.experiment.models),
        "terl_version": __version__,
        "git_revision": revisions[0],
        "git_revisions": revisions,
        "source_hash": hashes[0],
        "source_hashes": hashes,
        **dependency_versions(),
        "workers": workers,
        "started": started,
        "finished": finished,
        "lanes_done": sorted(lanes_done),
        "errors": errors,
        "lane_seconds": dict(sorted((lane_seconds or {}).items())),
    }
    atomic_write(run_dir / "run.json", json.dumps(meta, indent=2).encode())


def run_record(run_dir: Path) -> dict:
    """An existing ``run.json`` (empty if there is none or it cannot be read)."""
    try:
        return json.loads((Path(run_dir) / "run.json").read_text())
    except (OSError, ValueError):
        return {}


def _recorded(run_dir: Path, key: str):
    """``key`` of an existing ``run.json``, or None."""
    return run_record(run_dir).get(key)


def previous_lane_seconds(run_dir: Path) -> dict:
    """Lane wall times recorded in an existing ``run.json`` (empty if none)."""
    return _recorded(run_dir, "lane_seconds") or {}


def now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
