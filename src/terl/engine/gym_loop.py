"""The one Python trial loop: any Gymnasium environment with an agent that steps from
Python, for the lanes of plant ``gym`` and for :func:`terl.train`.

:func:`run_episode` owns the trial: reset, step, the end of a trial and its outcome, in
the outcome vocabulary of every plant (:data:`terl.engine.records.OUTCOMES`).  The agent
side is a ``start(obs)`` and a ``step(obs, reward, terminated, truncated)``: those of the
public agent :class:`terl.TERL` (in :func:`terl.train`) or of a lane's
:class:`LaneStepper`, which steps the lane's arrays through the same compiled entry points
(:mod:`terl.engine.steps`) with the same inputs and action map, so a lane of this plant
equals the public agent driven on the same environment, seeds and resets (tested).  Each
lane trial resets the environment with a seed drawn from the lane's environment stream,
so a lane's start states depend on its seed alone.
"""

from __future__ import annotations

from ..kernel.equations import STATUS_OK
from .records import OUTCOME_TIMEOUT, OUTCOMES, record_step
from .steps import run_python_trials

#: reset seeds are drawn below this bound (Gymnasium accepts any int >= 0)
SEED_BOUND = 2**31 - 1
#: the outcome of a termination that the environment does not name
OUTCOME_OTHER = OUTCOMES.index("other")


def outcome_code(info, terminated: bool, truncated: bool) -> int:
    """Index into OUTCOMES: the env's ``info["outcome"]`` where it is one of them, else
    ``timeout`` for a truncation and ``other`` for any other termination."""
    named = info.get("outcome") if isinstance(info, dict) else None
    if named in OUTCOMES:
        return OUTCOMES.index(named)
    return OUTCOME_TIMEOUT if truncated and not terminated else OUTCOME_OTHER


def run_episode(env, reset: dict, start, step, timeout: int | None = None):
    """One trial: ``env.reset(**reset)``, then ``start(obs)`` gives the first action and,
    after each env step, ``step(obs, reward, terminated, truncated)`` the next, until the env
    terminates or truncates the trial or ``timeout`` steps have run.  Returns (steps, sum of
    rewards, outcome code)."""
    obs, _ = env.reset(**reset)
    action = start(obs)
    total, t = 0.0, 0
    while True:
        t += 1
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        ended = bool(terminated)
        timed_out = bool(truncated) or (timeout is not None and t >= timeout)
        action = step(obs, float(reward), ended, timed_out)
        if ended or timed_out:
            return t, total, outcome_code(info, ended, timed_out)


class NonFinite(Exception):
    """A lane's step returned a non-finite status (``status``) at step ``t``."""

    def __init__(self, status: int, t: int):
        super().__init__(status, t)
        self.status, self.t = status, t


class LaneStepper:
    """The agent side of :func:`run_episode` for one lane trial of ``task``: the lane's arrays
    through the compiled (start, step) ``entries`` (:func:`terl.engine.steps.trial_entries`),
    as :meth:`terl.TERL.start` and :meth:`terl.TERL.step` drive them, plus the trace rows."""

    def __init__(self, lane, task: int, learning: bool, rng_agent, trace, entries):
        self.plant, self.buf, self.trace = lane.plant, lane.buf, trace
        self.entry_start, self.entry_step = entries
        self.args = (lane.agent, lane.hp, lane.grid, int(task), bool(learning), lane.buf, rng_agent)

    def start(self, obs):
        self.buf.theta[:] = self.plant.inputs(obs)
        self.u, self.t, self.cur = self.entry_start(*self.args), 0, 0
        if self.trace.shape[0]:
            record_step(self.trace, 0, self.buf, 0)
        return self.plant.action(self.buf.a[0])

    def step(self, obs, reward: float, terminated: bool, truncated: bool):
        self.t += 1
        self.cur = 1 - self.cur
        if not terminated:
            self.buf.theta[:] = self.plant.inputs(obs)
        status, self.u = self.entry_step(
            *self.args, self.t, self.cur, reward, terminated, truncated, float(self.u), self.trace
        )
        if status != STATUS_OK:
            raise NonFinite(status, self.t)
        return None if terminated or truncated else self.plant.action(self.buf.a[self.cur])


def run_trial(lane, task: int, learning: bool, rng_env, rng_agent, trace, entries):
    """One lane trial of ``task`` (:func:`run_episode` with a :class:`LaneStepper`); returns
    (steps, reward, outcome, status)."""
    plant = lane.plant
    reset = {
        "seed": int(rng_env.integers(SEED_BOUND)),
        "options": {plant.task_option: plant.task_names[task]},
    }
    stepper = LaneStepper(lane, task, learning, rng_agent, trace, entries)
    try:
        steps, total, outcome = run_episode(
            plant.env, reset, stepper.start, stepper.step, plant.timeout
        )
    except NonFinite as stop:
        return stop.t, 0.0, OUTCOME_TIMEOUT, stop.status
    return steps, total, outcome, STATUS_OK


def run_trials(lane, tasks, learning, rng_env, rng_agent, out, trace):
    """The Gymnasium counterpart of :func:`terl.engine.planar.run_trials` (same records)."""
    return run_python_trials(
        lane,
        tasks,
        learning,
        rng_agent,
        out,
        trace,
        lambda k, entries: run_trial(lane, k, learning, rng_env, rng_agent, trace, entries),
    )
