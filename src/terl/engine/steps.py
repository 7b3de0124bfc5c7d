"""The compiled entry points of one agent step, for the trial loops that step their plant
from Python (the iCub's MuJoCo scene, any Gymnasium environment) and for the public agent
:class:`terl.TERL`: thin wrappers of :func:`terl.agents.terl.agent_start` and
:func:`terl.agents.terl.agent_step`, the functions the compiled planar loop inlines."""

from __future__ import annotations

from .._jit import jit
from ..agents.terl import agent_start, agent_step
from .planar import record_step


@jit
def start(agent, hp, grid, task, learning, buf, rng_agent):
    """Compiled entry point of :func:`terl.agents.terl.agent_start`."""
    return agent_start(agent, hp, grid, task, learning, buf, rng_agent)


@jit
def step(agent, hp, grid, task, learning, buf, rng_agent, t, cur, r, ended, timed_out, u, trace):
    """Compiled entry point of :func:`terl.agents.terl.agent_step` (and the trace row)."""
    status, u = agent_step(agent, hp, grid, task, learning, buf, rng_agent, t, cur, r, ended,
                           timed_out, u)
    if not (ended or timed_out):
        record_step(trace, t, buf, cur)
    return status, u
