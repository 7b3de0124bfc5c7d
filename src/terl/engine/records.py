"""The per-trial records and step traces every trial loop writes (compiled planar and
iCub loops, the Gymnasium loop, :func:`terl.train`), and the one outcome vocabulary."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import jit
from ..kernel.equations import current_priors

OUTCOME_TARGET = 0
OUTCOME_TIMEOUT = 1
OUTCOMES = ("target", "timeout", "obstacle", "other")  #: outcome codes 0-3 (iCub: 2, 3)


class TrialRecords(NamedTuple):
    """Per-trial outputs of a block (row i = trial i), written at each trial's end."""

    steps: np.ndarray  #: (n,) int, reaching time
    reward: np.ndarray  #: (n,) sum of rewards
    outcome: np.ndarray  #: (n,) int, index into OUTCOMES
    actor_prior: np.ndarray  #: (n, E) g^AG of the trial's task (eq. 3)
    critic_prior: np.ndarray  #: (n, E) g^CG (eq. 9)
    actor_frozen: np.ndarray  #: (n, E) bool, actor experts frozen in the trial (Sec. 2.3.7)
    critic_frozen: np.ndarray  #: (n, E) bool
    actor_learning: np.ndarray  #: (n, E) actor g^L of the trial's last learning step (eq. 17)
    critic_learning: np.ndarray  #: (n, E) critic g^L
    copied: np.ndarray  #: (n, 4) int, the trial's copies (D37): actor from, to, critic ...


def trial_records(n: int, n_experts: int) -> TrialRecords:
    E = n_experts
    return TrialRecords(
        np.zeros(n, np.int64),
        np.zeros(n),
        np.zeros(n, np.int64),
        np.zeros((n, E)),
        np.zeros((n, E)),
        np.zeros((n, E), np.bool_),
        np.zeros((n, E), np.bool_),
        np.zeros((n, E)),
        np.zeros((n, E)),
        np.full((n, 4), -1, np.int64),
    )


@jit
def record_trial(agent, hp, task, buf, out, i, steps, reward, outcome):
    """Row i of ``out`` at the end of a trial of ``task``."""
    out.steps[i] = steps
    out.reward[i] = reward
    out.outcome[i] = outcome
    current_priors(agent, hp, task, out.actor_prior[i], out.critic_prior[i])
    copy_row(out.actor_frozen[i], buf.frozen_A)
    copy_row(out.critic_frozen[i], buf.frozen_C)
    copy_row(out.actor_learning[i], buf.g_LA)
    copy_row(out.critic_learning[i], buf.g_LC)
    copy_row(out.copied[i], buf.copied)


@jit(inline=True)
def copy_row(row, values):
    """``row[:] = values``, element by element (D92): a compiled slice assignment carries
    its shape-mismatch message, whose string formatting Numba compiles in every process
    and for every shape (~4 s of one core each); here the shapes agree by construction."""
    for k in range(values.shape[0]):
        row[k] = values[k]


def trace_width(n_joints: int, n_experts: int) -> int:
    """Columns of a trial trace (:func:`record_step`)."""
    return 3 * n_joints + n_experts * n_joints


@jit(inline=True)
def record_step(trace, t, buf, cur):
    """Row t of a trial trace: posture (J), executed action (J), a^A (J), a^A_e (E J)."""
    if t < trace.shape[0]:
        J = buf.theta.shape[0]
        for j in range(J):
            trace[t, j] = buf.theta[j]
            trace[t, J + j] = buf.a[cur, j]
            trace[t, 2 * J + j] = buf.a_A[j]
            for e in range(buf.a_E.shape[1]):
                trace[t, 3 * J + e * J + j] = buf.a_E[cur, e, j]
