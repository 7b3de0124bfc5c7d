"""One lane: one model, one seed, the whole sequential protocol (docs/spec.md §5).

A lane learns the tasks of ``experiment.tasks`` in order; after each task it
runs the forgetting test of Fig. 4: ``forgetting_trials`` trials of every task
learned so far with all learning rates 0 and the noise schedule unchanged
(phase ``before`` for the task just learned, ``after`` for the earlier ones).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np
import pyarrow as pa

from ..config import BASELINES, Config, ConfigError
from ..engine.plants import PLANTS
from ..engine.records import OUTCOMES, trace_width, trial_records
from ..kernel.equations import NONFINITE_QUANTITY, STATUS_OK, NumericalError, make_scratch
from ..kernel.features import make_grid
from ..kernel.models import agent_params, initial_state, n_experts
from ..seeding import (
    agent_generator,
    env_generator,
    forgetting_test_generators,
    generator_states,
    restore_generators,
    schedule_generator,
)
from .store import PER_EXPERT, lane_table

#: trials per compiled call: the granularity of progress reports
CHUNK = 50


def feature_grid(config: Config, low, high):
    """Eq. 1's grid over the joint box [low, high] (rad) of the plant."""
    f = config.features
    return make_grid(
        low, high, f.grid_size, f.units, f.sigma2, f.distance == "squared", f.tolerance
    )


def lane_generators(seed: int, model: str):
    """(env, agent, schedule) generators of a lane, from the seed alone (:mod:`terl.seeding`).

    The environment stream (start postures) and the schedule stream (the task
    of each interleaved trial) depend only on the seed, so all models of a seed
    face the same sequence of start postures and tasks in their learning trials;
    the agent stream (initialisation, noise) also depends on the model.
    """
    return env_generator(seed), agent_generator(seed, model), schedule_generator(seed)


class Lane:
    """The arm, the agent and the generators of one (model, seed) lane."""

    def __init__(self, config: Config, model: str, seed: int):
        self.config, self.model, self.seed = config, model, seed
        self.task_names = config.tasks
        self.plant = PLANTS[config.experiment.plant](config, self.task_names)
        self.grid = feature_grid(config, self.plant.low, self.plant.high)
        self.rng_env, self.rng_agent, self.rng_schedule = lane_generators(seed, model)
        self.hp = agent_params(model, config.agent, self.plant.action_span)
        self.agent = initial_state(
            model,
            config.agent,
            len(self.task_names),
            self.plant.n_joints,
            self.grid.n_features,
            self.rng_agent,
        )
        self.n_experts = self.agent.b_A.shape[0]
        self.buf = make_scratch(self.n_experts, self.grid, self.plant.n_joints)

    def checkpoint(self) -> tuple[dict, dict]:
        """The lane's state for a :class:`terl.experiments.store.LaneCheckpoint`: (arrays,
        JSON-able): the agent's parameters, its per-step buffers (the noise carries over
        trials when ``noise_reset`` is off) and the generators' states."""
        arrays = {f"agent.{k}": v for k, v in self.agent._asdict().items()}
        arrays.update({f"buf.{k}": v for k, v in self.buf._asdict().items()})
        return arrays, {"generators": generator_states(self._generators())}

    def restore(self, arrays: dict, meta: dict) -> None:
        """Set the lane to a state :meth:`checkpoint` gave (arrays and generators in place)."""
        for prefix, state in (("agent", self.agent), ("buf", self.buf)):
            for name, array in state._asdict().items():
                np.copyto(array, arrays[f"{prefix}.{name}"])
        restore_generators(self._generators(), meta["generators"])

    def _generators(self) -> tuple:
        return self.rng_env, self.rng_agent, self.rng_schedule

    @classmethod
    def trained(cls, config: Config, run_dir, model: str = "TERL", seed: int = 0) -> Lane:
        """A lane holding the saved final parameters of (model, seed) from ``run_dir``
        (``lanes/MODEL__seedN.agent.npz``); its generators start afresh."""
        from .store import load_agent_into

        lane = cls(config, model, seed)
        load_agent_into(lane.agent, run_dir, model, seed)
        return lane

    def trials(
        self,
        tasks: np.ndarray,
        learning: bool,
        trace: np.ndarray | None = None,
        generators=None,
        hand: np.ndarray | None = None,
        block: str = "",
        first_trial: int = 0,
    ) -> dict:
        """Run one trial per task index in ``tasks``; return their records as arrays
        ({field of :class:`terl.engine.records.TrialRecords`: array}).

        ``trace``, an array of shape (rows, 3J + EJ), receives the last trial step
        by step (posture, executed action, a^A, each expert's a^A_e; see
        :func:`terl.engine.records.record_step`).  ``generators`` (env, agent)
        replace the lane's own streams (forgetting tests); ``hand`` (rows, 3)
        receives the iCub hand position per step of the last trial.  ``block`` and
        ``first_trial`` (the index of ``tasks[0]`` in its block) only serve error messages.
        """
        if trace is not None and (
            trace.ndim != 2 or trace.shape[1] != trace_width(self.plant.n_joints, self.n_experts)
        ):
            raise ValueError(
                f"trace of shape {trace.shape} is not allowed: it needs "
                f"trace_width({self.plant.n_joints}, {self.n_experts}) = "
                f"{trace_width(self.plant.n_joints, self.n_experts)} columns"
            )
        rng_env, rng_agent = generators or (self.rng_env, self.rng_agent)
        out = trial_records(len(tasks), self.n_experts)
        done, status, step = self.plant.run(
            self,
            tasks.astype(np.int64),
            learning,
            rng_env,
            rng_agent,
            out,
            np.zeros((0, 0)) if trace is None else trace,
            hand,
        )
        if status != STATUS_OK:
            raise NumericalError(
                f"lane {self.model} seed {self.seed}: the {NONFINITE_QUANTITY[status]} became "
                f"NaN or inf at step {step} of trial {first_trial + done} of "
                f"{block or 'this block'} (task {self.task_names[tasks[done]]}, "
                f"{'learning' if learning else 'frozen'}); check the learning rates and "
                f"initial weights in the config"
            )
        return out._asdict()


def make_lane(config: Config, model: str, seed: int):
    """A :class:`Lane` of a TERL-family model, or a SAC baseline's lane (D83)."""
    if model in BASELINES:
        from .sac_lane import SACLane

        return SACLane(config, model, seed)
    return Lane(config, model, seed)


def lane_experts(model: str, config: Config) -> int:
    """E of a model's lane (a baseline's: 0)."""
    return 0 if model in BASELINES else n_experts(model, config.agent, len(config.tasks))


def run_lane(config: Config, model: str, seed: int, progress=None) -> pa.Table:
    """Run the whole protocol for one lane; return its per-trial table (see store.SCHEMA)."""
    return run_lane_with_agent(config, model, seed, progress)[0]


class Segment(NamedTuple):
    """Consecutive trials of a lane's protocol with one phase, block and learning switch."""

    phase: str  #: learn, or a forgetting test's before / after
    block: int
    tasks: np.ndarray  #: the task index of each trial
    learning: bool
    label: str  #: for error messages


def protocol_segments(config: Config, rng_schedule) -> list[Segment]:
    """The protocol of a lane (docs/spec.md §5) as segments, in order: each task's learning
    block, then the forgetting test of every task learned so far (phase ``before`` for the
    task just learned, ``after`` for the earlier ones); interleaved, one learning block of
    tasks drawn from ``rng_schedule``, then a test of each task."""
    exp, names = config.experiment, config.tasks
    index = {name: k for k, name in enumerate(names)}

    def test(phase, block, task):
        trials = np.full(exp.forgetting_trials, index[task])
        return Segment(phase, block, trials, False, f"block {block}'s forgetting test of {task}")

    if exp.schedule == "interleaved":
        tasks = rng_schedule.integers(len(names), size=exp.trials_per_task[0])
        segments = [Segment("learn", 0, tasks, True, "block 0 (interleaved learning)")]
        return segments + [test("before", 0, task) for task in names if exp.forgetting_trials]
    segments, learned = [], []
    for block, (task, n) in enumerate(zip(exp.tasks, exp.trials_per_task)):
        trials = np.full(n, index[task])
        segments.append(Segment("learn", block, trials, True, f"block {block} (learning {task})"))
        learned = learned if task in learned else [*learned, task]
        if exp.forgetting_trials:
            segments += [test("before" if t == task else "after", block, t) for t in learned]
    return segments


#: the per-trial columns a lane collects (store.SCHEMA's, less those of the lane's identity)
COLUMNS = ("phase", "block", "task", "trial", "steps", "reward", "outcome", *PER_EXPERT, "copied")


def run_lane_with_agent(config: Config, model: str, seed: int, progress=None, checkpoint=None):
    """:func:`run_lane`, also returning the lane's final :class:`AgentState`.

    With ``checkpoint`` (a :class:`terl.experiments.store.LaneCheckpoint`) the lane starts
    where its saved state left it, and offers its state after every chunk of trials; a
    resumed lane's records and parameters are those of an uninterrupted one, bit for bit."""
    lane = make_lane(config, model, seed)
    segments = protocol_segments(config, lane.rng_schedule)
    columns, position, generators = _resume(lane, segments, checkpoint)
    if progress is not None and columns["steps"]:
        progress(len(columns["steps"]))
    for i in range(position[0], len(segments)):
        segment = segments[i]
        first = position[1] if i == position[0] else 0
        if first == 0:
            # a forgetting test (one task, learning off) replays that task's own test streams
            generators = (
                None
                if segment.learning
                else forgetting_test_generators(seed, int(segment.tasks[0]))
            )
        for start in range(first, len(segment.tasks), CHUNK):
            chunk = segment.tasks[start : start + CHUNK]
            out = lane.trials(
                chunk,
                segment.learning,
                generators=generators,
                block=segment.label,
                first_trial=start,
            )
            _record(columns, segment, start, [lane.task_names[k] for k in chunk], out)
            if checkpoint is not None:  # before progress, which may stop the lane (a signal)
                after = start + CHUNK
                inside = after < len(segment.tasks)  # else the next segment makes its own
                where = (i, after) if inside else (i + 1, 0)
                checkpoint.offer(lane, where, columns, generators if inside else None)
            if progress is not None:
                progress(len(chunk))
    return lane_table(config, model, seed, columns), lane.agent


def _resume(lane, segments: list[Segment], checkpoint):
    """(columns, position, generators) a lane starts from: its checkpoint's, into which
    ``lane`` is restored, or a fresh start's."""
    saved = checkpoint.load() if checkpoint is not None else None
    if saved is None:
        return {name: [] for name in COLUMNS}, (0, 0), None
    lane.restore(*saved["lane"])
    generators = None
    if saved["test_generators"] is not None:  # stopped inside a forgetting test
        task = int(segments[saved["position"][0]].tasks[0])
        generators = forgetting_test_generators(lane.seed, task)
        restore_generators(generators, saved["test_generators"])
    return saved["columns"], saved["position"], generators


def _record(columns: dict, segment: Segment, start: int, names: list, out: dict) -> None:
    """Append a chunk's records (its first trial is trial ``start`` of ``segment``)."""
    n = len(out["steps"])
    columns["phase"] += [segment.phase] * n
    columns["block"] += [segment.block] * n
    columns["task"] += names
    columns["trial"] += list(range(start, start + n))
    for key in ("steps", "reward", "copied", *PER_EXPERT):
        columns[key] += list(out[key])
    columns["outcome"] += [OUTCOMES[o] for o in out["outcome"]]


def lane_trial_count(config: Config) -> int:
    """Trials one lane runs (learning and forgetting test), for progress bars: those of
    :func:`protocol_segments`, counted without building them (the memory check asks before
    any allocation, for configs of up to 10^12 trials)."""
    exp = config.experiment
    if exp.schedule == "interleaved":
        return exp.trials_per_task[0] + exp.forgetting_trials * len(config.tasks)
    total, learned = 0, []
    for task, n in zip(exp.tasks, exp.trials_per_task):
        learned = learned if task in learned else [*learned, task]
        total += n + exp.forgetting_trials * len(learned)
    return total


#: the environment variable that sets :func:`memory_limit` (bytes, or a size such as 64G)
MEMORY_LIMIT_VARIABLE = "TERL_MEMORY_LIMIT"
#: bytes a lane holds per trial (its records as Python lists, then as a table), plus per
#: expert: the estimate of :func:`lane_memory`
RECORD_BYTES, RECORD_BYTES_PER_EXPERT = 1000, 250
_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def memory_limit() -> tuple[int, str]:
    """(bytes, where from) a lane may use: ``TERL_MEMORY_LIMIT`` (bytes, or with a K, M, G
    or T suffix), else half this machine's physical memory."""
    raw = os.environ.get(MEMORY_LIMIT_VARIABLE, "").strip()
    if not raw:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf(
            "SC_PHYS_PAGES"
        ) // 2, f"half this machine's memory; {MEMORY_LIMIT_VARIABLE}=SIZE (e.g. 64G) changes it"
    text = raw.upper().removesuffix("B")
    unit = text[-1] if text[-1] in "KMGT" else ""
    try:
        return int(float(text.removesuffix(unit)) * _UNITS[unit]), f"{MEMORY_LIMIT_VARIABLE}={raw}"
    except ValueError:
        raise ConfigError(
            f"{MEMORY_LIMIT_VARIABLE} = {raw!r} is not allowed: give bytes or a "
            f"size such as 500M or 64G"
        ) from None


def lane_memory(config: Config, model: str, n_inputs: int, n_actions: int) -> dict:
    """An estimate of the bytes one lane holds: its weights and eq. 1's buffers (8-byte
    values: actor D x E x J, critic D x E, two D-long feature buffers of 16 bytes) and its
    records (:data:`RECORD_BYTES` + :data:`RECORD_BYTES_PER_EXPERT` x E per trial)."""
    D = config.features.grid_size**n_inputs
    E = n_experts(model, config.agent, len(config.tasks))
    trials = lane_trial_count(config)
    return {
        "weights": 8 * D * E * (n_actions + 1) + 32 * D,
        "records": trials * (RECORD_BYTES + RECORD_BYTES_PER_EXPERT * E),
        "D": D,
        "E": E,
        "trials": trials,
    }


def _size(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB", "PB"):
        if n < 1024 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1024


def check_lane_memory(config: Config) -> None:
    """Refuse, before any allocation, a config whose largest lane would need more memory
    than :func:`memory_limit`; the error names the fields that make it large, the
    estimate (:func:`lane_memory`) and the limit."""
    n_inputs, n_actions = PLANTS[config.experiment.plant].sizes(config)
    limit, source = memory_limit()
    for model in config.experiment.models:
        if model in BASELINES:  # SB3's replay buffer: 10^6 transitions of the env's sizes
            continue
        need = lane_memory(config, model, n_inputs, n_actions)
        total = need["weights"] + need["records"]
        if total <= limit:
            continue
        experts = (
            f"agent.n_experts = {need['E']}"
            if model in ("TERL", "TERLs")
            else f"{need['E']} expert(s)"
        )
        weights = (
            f"weights {_size(need['weights'])} (features.grid_size = "
            f"{config.features.grid_size}: {need['D']} features x {experts} x "
            f"{n_actions + 1})"
        )
        records = (
            f"records {_size(need['records'])} (experiment.trials_per_task = "
            f"{list(config.experiment.trials_per_task)}: {need['trials']} trials x "
            f"{experts})"
        )
        parts = (weights, records) if need["weights"] >= need["records"] else (records, weights)
        raise ConfigError(
            f"a {model} lane of this config needs about {_size(total)} of "
            f"memory, more than the limit of {_size(limit)} ({source}): "
            f"{parts[0]}, {parts[1]}"
        )
