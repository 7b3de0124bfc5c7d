"""The iCub trial loop: MuJoCo plant (:class:`terl.envs.icub.ICubScene`) + one agent.

MuJoCo steps from Python, so this loop is Python; each step calls the same
compiled agent functions as the planar loop, through the entry points of
:mod:`terl.engine.steps`.
"""

from __future__ import annotations

from ..agents.terl import STATUS_OK
from ..envs.icub import touch_outcome, touch_reward
from ..envs.icub_env import TASKS
from .planar import OUTCOME_TIMEOUT, OUTCOMES, record_step, record_trial
from .steps import trial_entries


def run_trial(lane, task: int, learning: bool, rng_agent, trace, hand=None, entries=None):
    """One trial from the start posture; returns (steps, reward, outcome, status).

    ``hand`` (rows, 3), if given, receives the hand position [m] per step; ``entries``:
    the compiled (start, step) of :func:`terl.engine.steps.trial_entries`.
    """
    scene, buf, icub = lane.plant.scene, lane.buf, lane.config.icub
    learning = bool(learning)
    start, step = entries or trial_entries(lane.agent, lane.hp, lane.grid, learning, buf,
                                           rng_agent, trace)
    args = (lane.agent, lane.hp, lane.grid, int(task), learning, buf, rng_agent)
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
    entries = trial_entries(lane.agent, lane.hp, lane.grid, learning, lane.buf, rng_agent,
                            trace)
    for i, k in enumerate(tasks):
        n, r, outcome, status = run_trial(lane, int(k), learning, rng_agent, trace, hand,
                                          entries)
        if status != STATUS_OK:
            return i, status, n
        record_trial(lane.agent, lane.hp, int(k), lane.buf, out, i, n, r, outcome)
    return len(tasks), STATUS_OK, 0
