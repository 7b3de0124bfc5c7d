"""One lane: one model, one seed, the whole sequential protocol (SPEC §5).

A lane learns the tasks of ``experiment.tasks`` in order; after each task it
runs the forgetting test of Fig. 4: ``forgetting_trials`` trials of every task
learned so far with all learning rates 0 and the noise schedule unchanged
(phase ``before`` for the task just learned, ``after`` for the earlier ones).
"""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa

from ..agents.features import make_grid
from ..agents.models import agent_params, initial_state
from ..agents.terl import make_scratch
from ..config import MODELS, Config
from ..agents.terl import NONFINITE_QUANTITY, STATUS_OK
from ..engine.planar import OUTCOMES, run_trials, trial_records
from ..envs.planar_arm import ArmParams
from .store import PER_EXPERT, lane_table

#: trials per compiled call: the granularity of progress reports
CHUNK = 50


class NumericalError(RuntimeError):
    """A lane produced NaN or inf; the message names the lane, block, task, trial, step and
    the quantity."""


def arm_params(config: Config, enforce_limits: bool = True) -> ArmParams:
    a = config.arm
    return ArmParams(L_s=a.L_s, L_e=a.L_e, S_e=a.S_e, M_e=a.M_e, I_s=a.I_s, I_e=a.I_e,
                     B_s=a.B_s, B_e=a.B_e, K_p=a.K_p, K_d=a.K_d, dt=a.dt,
                     shoulder_min=math.radians(a.shoulder_range_deg[0]),
                     shoulder_max=math.radians(a.shoulder_range_deg[1]),
                     elbow_min=math.radians(a.elbow_range_deg[0]),
                     elbow_max=math.radians(a.elbow_range_deg[1]),
                     enforce_limits=enforce_limits)


def feature_grid(config: Config, low, high):
    """Eq. 1's grid over the joint box [low, high] (rad) of the plant."""
    f = config.features
    return make_grid(low, high, f.grid_size, f.units, f.sigma2, f.distance == "squared",
                     f.tolerance)


class PlanarPlant:
    """The planar arm behind the plant interface; its trials run in the compiled loop."""

    n_joints = 2

    def __init__(self, config: Config, task_names):
        a = config.arm
        self.arm = arm_params(config)
        self.targets = np.array([config.targets[name] for name in task_names])
        self.radius, self.timeout = a.reach_radius, a.timeout
        self.low = np.radians([a.shoulder_range_deg[0], a.elbow_range_deg[0]])
        self.high = np.radians([a.shoulder_range_deg[1], a.elbow_range_deg[1]])

    @staticmethod
    def validate(config: Config) -> None:
        """Nothing beyond the config's own checks (targets within reach)."""

    def run(self, lane, tasks, learning, rng_env, rng_agent, out, trace, hand=None):
        if hand is not None:
            raise ValueError("hand trajectories are recorded for the iCub plant only")
        return run_trials(lane.agent, lane.hp, self.arm, lane.grid, self.targets, self.radius,
                          self.timeout, tasks, learning, rng_env, rng_agent, lane.buf, out,
                          trace)


class ICubPlant:
    """The iCub arm in MuJoCo behind the plant interface (Python loop, compiled agent)."""

    n_joints = 4

    def __init__(self, config: Config, task_names):
        from ..envs.icub import ICubScene

        self.scene = ICubScene(config.icub)
        self.timeout = config.icub.timeout
        self.low, self.high = self.scene.low, self.scene.high  # features span the action box

    @staticmethod
    def validate(config: Config) -> None:
        """Build the model (variant, joint ranges) and check every sphere can be touched."""
        from ..envs.icub import ICubScene, check_spheres_reachable
        check_spheres_reachable(ICubScene(config.icub))

    def run(self, lane, tasks, learning, rng_env, rng_agent, out, trace, hand=None):
        from ..engine import icub
        return icub.run_trials(lane, tasks, learning, rng_agent, out, trace, hand)


PLANTS = {"planar": PlanarPlant, "icub": ICubPlant}


def lane_generators(seed: int, model: str):
    """(env, agent, schedule) generators of a lane, from the seed alone.

    The environment stream (start postures) and the schedule stream (the task
    of each interleaved trial) depend only on the seed, so all models of a seed
    face the same sequence of start postures and tasks in their learning trials;
    the agent stream (initialisation, noise) also depends on the model.
    """
    env = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))
    agent = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1, MODELS.index(model))))
    schedule = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
    return env, agent, schedule


def forgetting_test_generators(seed: int, task: int):
    """(env, agent) generators of a forgetting test of ``task``: the same for every test of
    that task in the lane (and for every model), so the before and after tests replay the
    same start postures and noise draws and differ only by what the agent has learned."""
    env = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(3, task)))
    agent = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(4, task)))
    return env, agent


class Lane:
    """The arm, the agent and the generators of one (model, seed) lane."""

    def __init__(self, config: Config, model: str, seed: int):
        self.config, self.model, self.seed = config, model, seed
        self.task_names = config.tasks
        self.plant = PLANTS[config.experiment.plant](config, self.task_names)
        self.grid = feature_grid(config, self.plant.low, self.plant.high)
        self.rng_env, self.rng_agent, self.rng_schedule = lane_generators(seed, model)
        self.hp = agent_params(model, config.agent)
        self.agent = initial_state(model, config.agent, len(self.task_names),
                                   self.plant.n_joints, self.grid.n_features, self.rng_agent)
        self.n_experts = self.agent.W_A.shape[0]
        self.buf = make_scratch(self.n_experts, self.grid)

    def trials(self, tasks: np.ndarray, learning: bool, trace: np.ndarray | None = None,
               generators=None, hand: np.ndarray | None = None, block: str = "",
               first_trial: int = 0) -> dict:
        """Run one trial per task index in ``tasks``; return their records as arrays
        ({field of :class:`terl.engine.planar.TrialRecords`: array}).

        ``trace``, an array of shape (rows, 3J + EJ), receives the last trial step
        by step (posture, executed action, a^A, each expert's a^A_e; see
        :func:`terl.engine.planar.record_step`).  ``generators`` (env, agent)
        replace the lane's own streams (forgetting tests); ``hand`` (rows, 3)
        receives the iCub hand position per step of the last trial.  ``block`` and
        ``first_trial`` (the index of ``tasks[0]`` in its block) only serve error messages.
        """
        rng_env, rng_agent = generators or (self.rng_env, self.rng_agent)
        out = trial_records(len(tasks), self.n_experts)
        done, status, step = self.plant.run(self, tasks.astype(np.int64), learning, rng_env,
                                            rng_agent, out,
                                            np.zeros((0, 0)) if trace is None else trace, hand)
        if status != STATUS_OK:
            raise NumericalError(
                f"lane {self.model} seed {self.seed}: the {NONFINITE_QUANTITY[status]} became "
                f"NaN or inf at step {step} of trial {first_trial + done} of "
                f"{block or 'this block'} (task {self.task_names[tasks[done]]}, "
                f"{'learning' if learning else 'frozen'}); check the learning rates and "
                f"initial weights in the config")
        return out._asdict()


def run_lane(config: Config, model: str, seed: int, progress=None) -> pa.Table:
    """Run the whole protocol for one lane; return its per-trial table (see store.SCHEMA)."""
    return run_lane_with_agent(config, model, seed, progress)[0]


def run_lane_with_agent(config: Config, model: str, seed: int, progress=None):
    """:func:`run_lane`, also returning the lane's final :class:`AgentState`."""
    lane = Lane(config, model, seed)
    exp = config.experiment
    index = {name: k for k, name in enumerate(lane.task_names)}
    columns: dict[str, list] = {name: [] for name in
                                ("phase", "block", "task", "trial", "steps", "reward", "outcome",
                                 *PER_EXPERT, "copied")}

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
            chunk = tasks[start:start + CHUNK]
            parts.append(lane.trials(chunk, learning, generators=generators, block=block,
                                     first_trial=start))
            if progress is not None:
                progress(len(chunk))
        return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}

    if exp.schedule == "interleaved":
        tasks = lane.rng_schedule.integers(len(lane.task_names), size=exp.trials_per_task[0])
        out = block_of_trials(tasks, True, "block 0 (interleaved learning)")
        record("learn", 0, [lane.task_names[k] for k in tasks], out)
        if exp.forgetting_trials:
            for task in lane.task_names:
                record("before", 0, task, block_of_trials(
                    np.full(exp.forgetting_trials, index[task]), False,
                    f"block 0's forgetting test of {task}"))
        return lane_table(config, model, seed, columns), lane.agent
    learned: list[str] = []
    for block, (task, n) in enumerate(zip(exp.tasks, exp.trials_per_task)):
        record("learn", block, task, block_of_trials(np.full(n, index[task]), True,
                                                     f"block {block} (learning {task})"))
        if task not in learned:
            learned.append(task)
        if exp.forgetting_trials:
            for earlier in learned:
                phase = "before" if earlier == task else "after"
                record(phase, block, earlier, block_of_trials(
                    np.full(exp.forgetting_trials, index[earlier]), False,
                    f"block {block}'s forgetting test of {earlier}"))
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
