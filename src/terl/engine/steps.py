"""The compiled entry points of one agent step, for the trial loops that step their plant
from Python (any Gymnasium environment) and for the public agent
:class:`terl.TERL`: thin wrappers of :func:`terl.kernel.equations.agent_start` and
:func:`terl.kernel.equations.agent_step`, the functions the compiled planar and iCub loops call
(compiled once for all of them, D86)."""

from __future__ import annotations

import numpy as np

from .._jit import REFERENCE, cached, jit
from ..kernel.equations import STATUS_OK, agent_start, agent_step
from .records import record_step, record_trial


@jit(nrt=False)
def start(agent, hp, grid, task, learning, buf, rng_agent):
    """Compiled entry point of :func:`terl.kernel.equations.agent_start`."""
    return agent_start(agent, hp, grid, task, learning, buf, rng_agent)


@jit(nrt=False)
def step(agent, hp, grid, task, learning, buf, rng_agent, t, cur, r, ended, timed_out, u, trace):
    """Compiled entry point of :func:`terl.kernel.equations.agent_step` (and the trace row)."""
    status, u = agent_step(
        agent, hp, grid, task, learning, buf, rng_agent, t, cur, r, ended, timed_out, u
    )
    if not (ended or timed_out):
        record_step(trace, t, buf, cur)
    return status, u


def compiled_entry(function, args):
    """The compiled code of ``function`` (:func:`start` or :func:`step`) for the types of
    ``args``, callable from Python without Numba's per-call dispatch.

    A loop that steps its plant from Python calls one of these per step with arguments of
    unchanging types; resolving the overload once per block of trials (a few hundred µs)
    and calling its entry point saves about half of the ~25 µs a dispatched call costs
    here (the rest is unboxing the agent's tuples of arrays).  Same machine code, same
    results.  In reference mode: ``function`` itself.
    """
    if REFERENCE:
        return function
    types = tuple(function.typeof_pyval(a) for a in args)
    if types not in function.overloads:
        function.compile(types)  # loads the cached machine code (or compiles it once)
    return function.overloads[types].entry_point


def _entry_args(agent, hp, grid, learning: bool, buf, rng_agent, trace) -> dict:
    """Arguments of the types every caller passes, per entry point."""
    head = (agent, hp, grid, 0, bool(learning), buf, rng_agent)
    return {"start": head, "step": (*head, 1, 1, 0.0, False, False, 0.0, trace)}


ENTRIES = {"start": start, "step": step}


def trial_entries(agent, hp, grid, learning: bool, buf, rng_agent, trace):
    """(start, step) of :func:`compiled_entry` for the trials of one agent; call them with
    ``task``, ``t``, ``cur`` as int, ``learning``, ``ended``, ``timed_out`` as bool and
    ``r``, ``u`` as float."""
    args = _entry_args(agent, hp, grid, learning, buf, rng_agent, trace)
    return tuple(compiled_entry(ENTRIES[name], args[name]) for name in ("start", "step"))


def compile_agent_step(name: str, agent, hp, grid, buf, rng_agent) -> None:
    """Compile (or load from the cache) the entry point ``name`` (``"start"`` or
    ``"step"``), and with it the agent's per-step function every trial loop calls
    (:func:`terl.kernel.equations.agent_start` or ``agent_step``, D86): two processes
    compile the two side by side, before the loops that load them."""
    args = _entry_args(agent, hp, grid, True, buf, rng_agent, np.zeros((0, 0)))
    compiled_entry(ENTRIES[name], args[name])


def agent_step_is_compiled() -> bool:
    """Whether this source's Numba cache holds both per-step functions."""
    return cached("equations.agent_start-", "equations.agent_step-")


def run_python_trials(lane, tasks, learning, rng_agent, out, trace, trial):
    """The block loop of the plants stepped from Python (Gymnasium), the counterpart
    of :func:`terl.engine.planar.run_trials` (same records, same return value):
    ``trial(task, entries)`` runs one trial with the compiled (start, step) ``entries`` of
    :func:`trial_entries` and returns (steps, reward, outcome, status)."""
    entries = trial_entries(lane.agent, lane.hp, lane.grid, learning, lane.buf, rng_agent, trace)
    for i, k in enumerate(tasks):
        n, r, outcome, status = trial(int(k), entries)
        if status != STATUS_OK:
            return i, status, n
        record_trial(lane.agent, lane.hp, int(k), lane.buf, out, i, n, r, outcome)
    return len(tasks), STATUS_OK, 0
