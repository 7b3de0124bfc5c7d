"""The iCub trial loop: MuJoCo plant (:class:`terl.envs.icub.ICubScene`) + one agent.

MuJoCo steps from Python, so this loop is Python; each step calls the same
compiled agent functions as the planar loop, through the entry points of
:mod:`terl.engine.steps`.
"""

from __future__ import annotations

from ..agents.terl import STATUS_OK
from ..envs.icub import touch_outcome, touch_reward
from ..envs.icub_env import TASKS
from .planar import OUTCOME_TIMEOUT, OUTCOMES, record_step
from .steps import run_python_trials


def run_trial(lane, task: int, learning: bool, rng_agent, trace, entries, hand=None):
    """One trial from the start posture with the compiled (start, step) ``entries``
    (:func:`terl.engine.steps.trial_entries`); returns (steps, reward, outcome, status).

    ``hand`` (rows, 3), if given, receives the hand position [m] per step.
    """
    scene, buf, icub = lane.plant.scene, lane.buf, lane.config.icub
    start, step = entries
    args = (lane.agent, lane.hp, lane.grid, int(task), bool(learning), buf, rng_agent)
    buf.theta[:] = scene.reset()
    if hand is not None:
        hand[0] = scene.hand()
    u = start(*args)
    if trace.shape[0]:
        record_step(trace, 0, buf, 0)
    reward, cur = 0.0, 0
    for t in range(1, icub.timeout + 1):
        prev, cur = cur, 1 - cur
        angles, _, touched = scene.step(buf.a[prev])
        outcome = touch_outcome(touched, TASKS[task])
        r = touch_reward(outcome, icub)
        reward += r
        buf.theta[:] = angles
        if hand is not None and t < len(hand):
            hand[t] = scene.hand()
        status, u = step(*args, t, cur, float(r), touched is not None, t == icub.timeout,
                         float(u), trace)
        if status != STATUS_OK:
            return t, reward, OUTCOME_TIMEOUT, status
        if touched is not None:
            return t, reward, OUTCOMES.index(outcome), STATUS_OK
    return icub.timeout, reward, OUTCOME_TIMEOUT, STATUS_OK


def run_trials(lane, tasks, learning, rng_agent, out, trace, hand=None):
    """The iCub counterpart of :func:`terl.engine.planar.run_trials` (same records)."""
    return run_python_trials(lane, tasks, learning, rng_agent, out, trace,
                             lambda k, entries: run_trial(lane, k, learning, rng_agent, trace,
                                                          entries, hand))
