"""One lane: one model, one seed, the whole sequential protocol (docs/spec.md §5).

A lane learns the tasks of ``experiment.tasks`` in order; after each task it
runs the forgetting test of Fig. 4: ``forgetting_trials`` trials of every task
learned so far with all learning rates 0 and the noise schedule unchanged
(phase ``before`` for the task just learned, ``after`` for the earlier ones).
"""

from __future__ import annotations

import os

import numpy as np
import pyarrow as pa

from ..config import BASELINES, Config, ConfigError
from ..engine.plants import PLANTS
from ..engine.records import OUTCOMES, trace_width, trial_records
from ..kernel.equations import NONFINITE_QUANTITY, STATUS_OK, NumericalError, make_scratch
from ..kernel.features import make_grid
from ..kernel.models import agent_params, initial_state, n_experts
from ..seeding import agent_generator, env_generator, forgetting_test_generators, schedule_generator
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


def run_lane_with_agent(config: Config, model: str, seed: int, progress=None):
    """:func:`run_lane`, also returning the lane's final :class:`AgentState`."""
    lane = make_lane(config, model, seed)
    exp = config.experiment
    index = {name: k for k, name in enumerate(lane.task_names)}
    columns: dict[str, list] = {
        name: []
        for name in (
            "phase",
            "block",
            "task",
            "trial",
            "steps",
            "reward",
            "outcome",
            *PER_EXPERT,
            "copied",
        )
    }

    def record(phase, block, task, out):
        """Append a block's records; ``task`` is a name or (interleaved) one name per trial."""
        n = len(out["steps"])
        columns["phase"] += [phase] * n
        columns["block"] += [block] * n
        columns["task"] += [task] * n if isinstance(task, str) else list(task)
        columns["trial"] += list(range(n))
        for key in ("steps", "reward", "copied", *PER_EXPERT):
            columns[key] += list(out[key])
        columns["outcome"] += [OUTCOMES[o] for o in out["outcome"]]

    def block_of_trials(tasks, learning, block):
        # a forgetting test (one task, learning off) replays that task's own test streams
        generators = None if learning else forgetting_test_generators(seed, int(tasks[0]))
        parts = []
        for start in range(0, len(tasks), CHUNK):
            chunk = tasks[start : start + CHUNK]
            parts.append(
                lane.trials(chunk, learning, generators=generators, block=block, first_trial=start)
            )
            if progress is not None:
                progress(len(chunk))
        return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}

    if exp.schedule == "interleaved":
        tasks = lane.rng_schedule.integers(len(lane.task_names), size=exp.trials_per_task[0])
        out = block_of_trials(tasks, True, "block 0 (interleaved learning)")
        record("learn", 0, [lane.task_names[k] for k in tasks], out)
        if exp.forgetting_trials:
            for task in lane.task_names:
                record(
                    "before",
                    0,
                    task,
                    block_of_trials(
                        np.full(exp.forgetting_trials, index[task]),
                        False,
                        f"block 0's forgetting test of {task}",
                    ),
                )
        return lane_table(config, model, seed, columns), lane.agent
    learned: list[str] = []
    for block, (task, n) in enumerate(zip(exp.tasks, exp.trials_per_task)):
        record(
            "learn",
            block,
            task,
            block_of_trials(np.full(n, index[task]), True, f"block {block} (learning {task})"),
        )
        if task not in learned:
            learned.append(task)
        if exp.forgetting_trials:
            for earlier in learned:
                phase = "before" if earlier == task else "after"
                record(
                    phase,
                    block,
                    earlier,
                    block_of_trials(
                        np.full(exp.forgetting_trials, index[earlier]),
                        False,
                        f"block {block}'s forgetting test of {earlier}",
                    ),
                )
    return lane_table(config, model, seed, columns), lane.agent


def lane_trial_count(config: Config) -> int:
    """Trials one lane runs (learning and forgetting test), for progress bars."""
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
