"""The results store: one Parquet file per lane, with the run's metadata beside it.

Layout of a run directory::

    config.toml            the full config; `terl run --config config.toml` reruns it
    run.json               config, seeds, package version, git revision(s), source hash(es)
                           (terl._source.source_hash), times, lanes done
                           (with the wall seconds of each lane run in this session)
    lanes/MODEL__seedN.parquet   per-trial records of one lane (schema below)
    lanes/MODEL__seedN.agent.npz the lane's final agent parameters (AgentState fields)
    summary.csv, *.png     written by `terl report`

A lane file appears only complete: it is written under a temporary name and
renamed into place (atomic on POSIX), so a half-written file is never taken for
a finished lane.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import warnings
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .._source import source_hash
from ..config import Config, ConfigError

#: Per-trial columns of every lane file.
SCHEMA = pa.schema([
    pa.field("experiment", pa.string(), metadata={"doc": "experiment name (same, similar, ...)"}),
    pa.field("preset", pa.string(), metadata={"doc": "agent preset (reproduce, paper)"}),
    pa.field("model", pa.string(), metadata={"doc": "SIM, EXP, TERL or TERLs"}),
    pa.field("seed", pa.int64(), metadata={"doc": "lane seed"}),
    pa.field("phase", pa.string(), metadata={"doc": "learn, or the forgetting test's "
                                             "before (task just learned) / after (earlier task)"}),
    pa.field("block", pa.int64(), metadata={"doc": "position in experiment.tasks of the learning "
                                            "block (learn) or of the block just finished (tests)"}),
    pa.field("task", pa.string(), metadata={"doc": "task (target) name"}),
    pa.field("trial", pa.int64(), metadata={"doc": "trial index within its block and phase"}),
    pa.field("steps", pa.int64(), metadata={"doc": "reaching time in steps (timeout on failure)"}),
    pa.field("reward", pa.float64(), metadata={"doc": "sum of rewards in the trial (planar: 1 "
                                               "or 0; iCub: 1, -0.5 or 0)"}),
    pa.field("outcome", pa.string(), metadata={"doc": "target or timeout (iCub also: obstacle, "
                                               "other = the other target)"}),
    pa.field("actor_prior", pa.list_(pa.float64()),
             metadata={"doc": "actor priors g^AG of the trial's task at trial end (eq. 3)"}),
    pa.field("critic_prior", pa.list_(pa.float64()),
             metadata={"doc": "critic priors g^CG of the trial's task at trial end (eq. 9)"}),
    pa.field("actor_frozen", pa.list_(pa.bool_()),
             metadata={"doc": "actor experts frozen during the trial (Sec. 2.3.7; "
                       "freeze_scope 'current_task': at its last step)"}),
    pa.field("critic_frozen", pa.list_(pa.bool_()),
             metadata={"doc": "critic experts frozen during the trial"}),
    pa.field("actor_learning", pa.list_(pa.float64()),
             metadata={"doc": "actor learning responsibilities g^L at the trial's last learning "
                       "step (eq. 17; SIM/EXP: their expert's share); stale in frozen trials"}),
    pa.field("critic_learning", pa.list_(pa.float64()),
             metadata={"doc": "critic learning responsibilities g^LCG at the last learning step"}),
    pa.field("copied", pa.list_(pa.int64()),
             metadata={"doc": "copies made at the trial's end (agent.recruit_copy, decision "
                       "37): [actor source, actor copy, critic source, critic copy], -1 = none"}),
])
#: the per-expert list columns (one value per expert)
PER_EXPERT = ("actor_prior", "critic_prior", "actor_frozen", "critic_frozen", "actor_learning",
              "critic_learning")


def lane_table(config: Config, model: str, seed: int, columns: dict) -> pa.Table:
    n = len(columns["steps"])
    data = {"experiment": [config.experiment.name] * n, "preset": [config.preset] * n,
            "model": [model] * n, "seed": [seed] * n, **columns}
    for key in (*PER_EXPERT, "copied"):
        data[key] = [row.tolist() for row in data[key]]
    return pa.Table.from_pydict(data, schema=SCHEMA)


def lane_path(run_dir: Path, model: str, seed: int) -> Path:
    return Path(run_dir) / "lanes" / f"{model}__seed{seed}.parquet"


def agent_path(run_dir: Path, model: str, seed: int) -> Path:
    return Path(run_dir) / "lanes" / f"{model}__seed{seed}.agent.npz"


def write_agent(agent, path: Path) -> None:
    """Save the final agent parameters atomically (``numpy.savez``, one array per field)."""
    import numpy as np

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
    np.savez(tmp, **agent._asdict())
    os.replace(tmp, path)


def load_agent(run_dir: Path, model: str, seed: int) -> dict:
    """The saved final parameters of a lane, {field: array}."""
    import numpy as np

    with np.load(agent_path(run_dir, model, seed)) as data:
        return {key: data[key] for key in data.files}


def load_agent_into(state, run_dir: Path, model: str, seed: int) -> None:
    """Overwrite ``state`` (an :class:`terl.agents.terl.AgentState`) with a lane's saved final
    parameters; a shape that the config does not give is refused."""
    from ..agents.models import adopt_saved

    for name, value in load_agent(run_dir, model, seed).items():
        target = getattr(state, name)
        value = adopt_saved(name, value, target.shape)
        if target.shape != value.shape:
            raise ValueError(f"{run_dir}: the saved {name} of {model} seed {seed} has shape "
                             f"{value.shape}, the run's config gives {target.shape}")
        target[...] = value


def write_lane(table: pa.Table, path: Path) -> None:
    """Write a lane file atomically: temporary file, fsync, rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    with open(tmp, "rb") as handle:
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def load_results(run_dir: str | Path) -> pa.Table:
    """All finished lanes of a run directory as one table (sorted by model, seed)."""
    run_dir = Path(run_dir)
    files = sorted((run_dir / "lanes").glob("*.parquet")) if (run_dir / "lanes").is_dir() else []
    if not files:
        raise FileNotFoundError(f"{str(run_dir)!r} holds no finished lane "
                                f"(expected files lanes/*.parquet written by `terl run`)")
    return pa.concat_tables([pq.read_table(f, schema=SCHEMA) for f in files])


def git_revision() -> str:
    """The git revision of the package source (``+dirty`` if modified), or ``unknown``."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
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
    saved = run_dir / "config.toml"
    if saved.exists():
        previous = Config.from_toml(saved)
        if previous.to_dict() != config.to_dict():
            raise ConfigError(f"{str(run_dir)!r} holds a run with a different config; resume it "
                              f"with `--config {saved}` or choose another --out")
        started_with = _recorded(run_dir, "source_hash")
        if started_with not in (None, source_hash()):
            if not allow_code_change:
                raise CodeChangedError(
                    f"{str(run_dir)!r} was started by terl source {started_with}, this is "
                    f"{source_hash()}: its finished lanes hold the older code's results. Choose "
                    f"another --out, or pass --allow-code-change to resume anyway")
            warnings.warn(f"resuming {str(run_dir)!r}, started by terl source {started_with}, "
                          f"with source {source_hash()} (--allow-code-change): lanes finished "
                          f"before keep the results of the older code", stacklevel=2)
    else:
        tmp = saved.with_name(".config.toml.tmp")
        tmp.write_text(config.to_toml())
        os.replace(tmp, saved)


def write_metadata(run_dir: Path, config: Config, started: str, finished: str | None,
                   lanes_done: list[str], errors: list[str], workers: int,
                   lane_seconds: dict | None = None) -> None:
    import numba
    import numpy

    from .. import __version__
    revision = git_revision()
    revisions = _recorded(run_dir, "git_revisions") or []
    revisions = revisions if revision in revisions else [*revisions, revision]
    hashes = _recorded(run_dir, "source_hashes") or []
    hashes = hashes if source_hash() in hashes else [*hashes, source_hash()]
    meta = {
        "config": config.to_dict(), "seeds": list(config.experiment.seeds),
        "models": list(config.experiment.models), "terl_version": __version__,
        "git_revision": revisions[0], "git_revisions": revisions,
        "source_hash": hashes[0], "source_hashes": hashes,
        "python": platform.python_version(),
        "numpy": numpy.__version__, "numba": numba.__version__,
        "pyarrow": pa.__version__, "machine": platform.machine(),
        "workers": workers, "started": started, "finished": finished,
        "lanes_done": sorted(lanes_done), "errors": errors,
        "lane_seconds": dict(sorted((lane_seconds or {}).items())),
    }
    tmp = run_dir / ".run.json.tmp"
    tmp.write_text(json.dumps(meta, indent=2))
    os.replace(tmp, run_dir / "run.json")


def _recorded(run_dir: Path, key: str):
    """``key`` of an existing ``run.json``, or None."""
    try:
        return json.loads((Path(run_dir) / "run.json").read_text()).get(key)
    except (OSError, ValueError):
        return None


def previous_lane_seconds(run_dir: Path) -> dict:
    """Lane wall times recorded in an existing ``run.json`` (empty if none)."""
    return _recorded(run_dir, "lane_seconds") or {}


def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
