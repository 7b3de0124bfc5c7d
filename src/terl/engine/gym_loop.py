"""The trial loop of any Gymnasium environment with one lane's agent (plant ``gym``).

The environment steps from Python; the agent steps through the compiled entry points of
:mod:`terl.engine.steps`, exactly as :class:`terl.TERL` drives it (the same inputs, the
same action map, the same end of a trial), so a lane of this plant equals the public
agent driven by hand on the same environment, seeds and resets (tested).  Each trial
resets the environment with a seed drawn from the lane's environment stream, so a lane's
start states depend on its seed alone.
"""

from __future__ import annotations

from ..agents.terl import STATUS_OK
from .planar import OUTCOME_TIMEOUT, OUTCOMES, record_step
from .steps import run_python_trials

#: reset seeds are drawn below this bound (Gymnasium accepts any int >= 0)
SEED_BOUND = 2**31 - 1


def outcome_code(info, terminated: bool, truncated: bool) -> int:
    """Index into OUTCOMES: the env's ``info["outcome"]`` where it is one of them, else
    ``timeout`` for a truncation and ``other`` for any other termination."""
    named = info.get("outcome") if isinstance(info, dict) else None
    if named in OUTCOMES:
        return OUTCOMES.index(named)
    return OUTCOME_TIMEOUT if truncated and not terminated else OUTCOMES.index("other")


def run_trial(lane, task: int, learning: bool, rng_env, rng_agent, trace, entries):
    """One trial of ``task`` with the compiled (start, step) ``entries``
    (:func:`terl.engine.steps.trial_entries`); returns (steps, reward, outcome, status)."""
    plant, buf = lane.plant, lane.buf
    start, step = entries
    args = (lane.agent, lane.hp, lane.grid, int(task), bool(learning), buf, rng_agent)
    obs, _ = plant.env.reset(seed=int(rng_env.integers(SEED_BOUND)),
                             options={plant.task_option: plant.task_names[task]})
    buf.theta[:] = plant.inputs(obs)
    u = start(*args)
    if trace.shape[0]:
        record_step(trace, 0, buf, 0)
    total, cur, t = 0.0, 0, 0
    while True:
        t += 1
        prev, cur = cur, 1 - cur
        obs, reward, terminated, truncated, info = plant.env.step(plant.action(buf.a[prev]))
        total += float(reward)
        ended, timed_out = bool(terminated), bool(truncated) or t >= plant.timeout
        if not ended:
            buf.theta[:] = plant.inputs(obs)
        status, u = step(*args, t, cur, float(reward), ended, timed_out, float(u), trace)
        if status != STATUS_OK:
            return t, total, OUTCOME_TIMEOUT, status
        if ended or timed_out:
            return t, total, outcome_code(info, ended, timed_out), STATUS_OK


def run_trials(lane, tasks, learning, rng_env, rng_agent, out, trace):
    """The Gymnasium counterpart of :func:`terl.engine.planar.run_trials` (same records)."""
    return run_python_trials(lane, tasks, learning, rng_agent, out, trace,
                             lambda k, entries: run_trial(lane, k, learning, rng_env, rng_agent,
                                                          trace, entries))
