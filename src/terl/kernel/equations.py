"""TERL: the paper's equations 2-23 and Sec. 2.3.7, one function per concept.

Everything here is plain Python over NumPy arrays, compiled by Numba through
:func:`terl._jit.jit` (or run as the NumPy reference).  The same functions serve
TERL, TERLs, SIM and EXP (see :mod:`terl.kernel.models`): SIM and EXP are the
case of a *fixed* gating that gives each task one expert of its own (SIM: one
expert for every task; EXP: one expert per task, i.e. the task-replicated
features and biases of Sec. 3.1).

Time indexing (Sec. 2.3): at step ``t`` the agent first runs its forward pass
on the state ``s_t`` with the weights as they stand (:func:`forward`), then
computes delta_t (eqs. 12-13) and applies the step-``t`` updates
(:func:`learn`), which use the quantities stored at ``t - 1`` (features
f_{t-1}, priors g_{t-1}, expert actions a^A_{e,t-1}, executed action a_{t-1}).
Quantities of steps ``t - 1`` and ``t`` live in two rows of each buffer of
:class:`Scratch`; ``prev`` and ``cur`` index them.  :func:`agent_start` and
:func:`agent_step` are the whole per-step interface a plant's trial loop uses.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._exp import exp
from .._jit import jit
from .features import features


class AgentParams(NamedTuple):
    """Hyperparameters (Table 2) and the switches of docs/spec.md §0/§3, in kernel form."""

    kappa: float  #: soft-max temperature, eqs. 3 and 9
    sigma2_actor_gating: float  #: sigma_AG^2, eq. 14
    sigma2_critic_gating: float  #: sigma_CG^2, eq. 19
    gamma: float  #: discount factor, eqs. 12-13
    eta_actor_gating: float  #: eta^AG, eq. 16
    eta_critic_gating: float  #: eta^CG, eq. 21
    eta_actor: float  #: eta^A, eq. 18
    eta_critic: float  #: eta^C, eq. 22
    epsilon: float  #: noise amplitude, eq. 23
    tau: float  #: noise filter constant, eq. 23
    exploitation_steps: int  #: M of the u_t schedule (Sec. 2.3.8)
    v: float  #: u_t in the exploitation phase
    beta: float  #: decay of u_t in the exploration phase
    zeta: float  #: eq. 17 coefficient
    learning_ranks: int  #: ranks below this learn (eq. 17 truncation)
    freeze_threshold: float  #: prior above which an expert stops learning (Sec. 2.3.7)
    centred_noise: bool  #: True: a = a^A + (1-u) a^N (docs/spec.md §3.2); False: eq. 7
    learn_actor_bias: bool  #: train b^A with eq. 18 (feature = 1)
    learn_critic_bias: bool  #: train b^C with eq. 22 (feature = 1)
    eq16_current_posterior: bool  #: True: h_t in eq. 16 (docs/spec.md §3.3); False: h_{t-1}
    freezing: bool  #: apply Sec. 2.3.7 at all (off for SIM/EXP)
    #: agent.freeze_scope == 'other_tasks': key on other trained tasks (docs/spec.md §3.4);
    #: False: the current task
    freeze_scope_other_tasks: bool
    gating_learned: bool  #: TERL gating (eqs. 2-3, 8-9, 14-17, 19-21); False: fixed per task
    bootstrap_timeout: bool  #: v_T = v(s_T) at timeout instead of 0
    noise_reset: bool  #: a^N = 0 at each trial start
    recruit_copy: bool  #: a task settled on a frozen expert learns on a copy of it (D37)
    failure_memory: float  #: lambda of each task's running failure rate (D39b)
    failure_exploration: bool  #: M shrinks to M (1 - phi_k) for task k (D62)
    failure_clock: bool  #: M shrinks by the task's run of failure-ended trials (D71)
    recruit_failure_rate: float  #: a copy needs the task's failure rate above this
    freeze_failure_rate: float  #: another task freezes experts only at phi <= this (D85)
    #: ... or once it has had this many learning trials (D96; 0: never, D85 alone)
    freeze_after_trials: int
    baseline_rate: float  #: agent.baseline_rate resolved: SIM/EXP g^L of their one expert,
    #: 1 or eq. 17's rank-0 share
    external_features: bool  #: the caller writes f_t into the buffers (a user feature map)
    gating_scale: np.ndarray  #: (J,) eq. 14's weight of each action entry's squared difference


class AgentState(NamedTuple):
    """All learned parameters of one agent (mutated in place by :func:`learn`).

    The expert weights are stored feature-major, ``W_A[d, e, j]`` = w^A_ejd and
    ``W_C[d, e]`` = w^C_ed, so that eqs. 4 and 10 add one feature's term to every
    expert's sum from contiguous memory (:func:`expert_actions`);
    :func:`expert_weights` gives the paper's (E, J, D) and (E, D) views.
    """

    W_A: np.ndarray  #: (D, E, J) actor expert weights w^A_ejd, eq. 4 (feature-major)
    b_A: np.ndarray  #: (E, J) actor expert biases, eq. 4
    W_C: np.ndarray  #: (D, E) critic expert weights w^C_ed, eq. 10 (feature-major)
    b_C: np.ndarray  #: (E,) critic expert biases, eq. 10
    W_AG: np.ndarray  #: (K, E) actor gating weights (row k = column k of W^AG), eq. 2
    W_CG: np.ndarray  #: (K, E) critic gating weights, eq. 8
    tie_rank: np.ndarray  #: (K, E) int, fixed random order that breaks ties in eq. 17
    expert_of_task: np.ndarray  #: (K,) int, the fixed expert of each task (SIM/EXP)
    learning_trials: np.ndarray  #: (K,) int, learning trials of each task so far (0: untrained)
    failure_rate: np.ndarray  #: (K,) running failure rate of each task's learning trials
    failure_steps: np.ndarray  #: (K,) steps of each task's run of failure-ended trials, <= M


class Scratch(NamedTuple):
    """Per-step buffers; row ``prev``/``cur`` of each holds step t-1/t."""

    theta: np.ndarray  #: (I,) the inputs of eq. 1 (the arms: joint angles [rad])
    s: np.ndarray  #: (I,) state in feature units
    window: np.ndarray  #: (3, I) int, feature window
    offsets: np.ndarray  #: (I, n) squared per-dimension distances to the centres
    index: np.ndarray  #: (2, D) int, non-zero feature indices
    value: np.ndarray  #: (2, D) their values f_d
    nnz: np.ndarray  #: (2,) int, number of non-zero features
    g_A: np.ndarray  #: (2, E) actor priors
    g_C: np.ndarray  #: (2, E) critic priors
    h_A: np.ndarray  #: (2, E) actor posteriors
    a_E: np.ndarray  #: (2, E, J) actor expert actions
    a: np.ndarray  #: (2, J) executed actions
    v_E: np.ndarray  #: (2, E) critic expert values
    v_global: np.ndarray  #: (2,) global values v_t (eq. 11)
    a_A: np.ndarray  #: (J,) global actor action
    a_N: np.ndarray  #: (J,) noise generator state
    delta: np.ndarray  #: (1,) global TD error delta_t of the last step
    td_E: np.ndarray  #: (E,) critic expert TD errors
    likelihood: np.ndarray  #: (E,)
    h_C: np.ndarray  #: (E,) critic posteriors
    g_LA: np.ndarray  #: (E,) actor learning responsibilities
    g_LC: np.ndarray  #: (E,) critic learning responsibilities
    frozen_A: np.ndarray  #: (E,) bool
    frozen_C: np.ndarray  #: (E,) bool
    tmp: np.ndarray  #: (E,)
    usage: np.ndarray  #: (E,) highest prior of each expert over the other trained tasks
    copied: np.ndarray  #: (4,) int: actor (from, to), critic (from, to) of this trial's copy, or -1


def expert_weights(state: AgentState) -> tuple[np.ndarray, np.ndarray]:
    """(W^A as (E, J, D), W^C as (E, D)): views of the stored feature-major weights in
    the paper's indexing (expert, joint, feature)."""
    return state.W_A.transpose(1, 2, 0), state.W_C.T


def make_scratch(n_experts: int, grid, n_actions: int | None = None) -> Scratch:
    """Buffers for ``grid``'s inputs (I = its dimensions) and ``n_actions`` outputs (J;
    default I, the arms' desired joint angles)."""
    E, I, D = n_experts, grid.start.shape[0], grid.n_features
    J = I if n_actions is None else n_actions
    z = np.zeros
    return Scratch(
        z(I),
        z(I),
        z((3, I), np.int64),
        z((I, grid.n_per_dim)),
        z((2, D), np.uint64),
        z((2, D)),
        z(2, np.int64),
        z((2, E)),
        z((2, E)),
        z((2, E)),
        z((2, E, J)),
        z((2, J)),
        z((2, E)),
        z(2),
        z(J),
        z(J),
        z(1),
        z(E),
        z(E),
        z(E),
        z(E),
        z(E),
        z(E, np.bool_),
        z(E, np.bool_),
        z(E),
        z(E),
        np.full(4, -1, np.int64),
    )


# --- gating networks: functioning -------------------------------------------


@jit(inline=True)
def prior(gating_row, kappa, out):
    """Eqs. 2-3 (actor) and 8-9 (critic): g_e = softmax_e(p_e / kappa), p = W z.

    With the one-hot task vector z, p = W z is the task's row of weights.
    """
    top = gating_row[0]
    for e in range(1, gating_row.shape[0]):
        top = max(top, gating_row[e])
    total = 0.0
    for e in range(gating_row.shape[0]):
        out[e] = exp((gating_row[e] - top) / kappa)
        total += out[e]
    for e in range(gating_row.shape[0]):
        out[e] /= total


@jit(inline=True)
def fixed_prior(expert, out):
    """SIM and EXP: the task's own expert has prior 1, all others 0."""
    out[:] = 0.0
    out[expert] = 1.0


# --- experts: functioning ---------------------------------------------------


@jit(inline=True)
def logistic(p):
    """Eq. 5: 1 / (1 + e^-p), without overflow for any p.

    Below p = -700, e^-p would overflow (an error in reference mode, inf in compiled
    code); there 1 / (1 + e^-p) equals e^p to double precision.  Above, the printed
    form is kept, so results are bit-identical to it wherever it is finite.
    """
    if p < -700.0:
        return exp(p)
    return 1.0 / (1.0 + exp(-p))


@jit(inline=True)
def expert_actions(W_A, b_A, index, value, nnz, out):
    """Eqs. 4-5: a^A_e = logistic(W^A_e f + b^A_e) for every expert e.

    ``W_A`` is feature-major (D, E, J).  Each sum p_ej = b_ej + sum_k w_ej,d_k f_k is
    accumulated in the order of k, and every (e, j) sum advances by the term of feature
    d_k together, from the contiguous row ``W_A[d_k]``: the same operations in the same
    order per sum, hence the same result bit for bit, over E J independent sums at once.
    """
    n_experts, n_joints = b_A.shape
    rows = n_experts * n_joints
    W = W_A.reshape(W_A.shape[0], rows)
    b = b_A.reshape(rows)
    p = out.reshape(rows)
    for r in range(rows):
        p[r] = b[r]
    for k in range(nnz):
        d, f = index[k], value[k]
        for r in range(rows):
            p[r] += W[d, r] * f
    for r in range(rows):
        p[r] = logistic(p[r])


@jit(inline=True)
def critic_values(W_C, b_C, index, value, nnz, out):
    """Eq. 10: v^C_e = w^C_e . f + b^C_e for every expert e (``W_C`` feature-major (D, E);
    summed in the order of k, every expert together, as in :func:`expert_actions`)."""
    for e in range(b_C.shape[0]):
        out[e] = b_C[e]
    for k in range(nnz):
        d, f = index[k], value[k]
        for e in range(b_C.shape[0]):
            out[e] += W_C[d, e] * f


@jit(inline=True)
def mix_actions(g, a_E, out):
    """Eq. 6: a^A = sum_e g^AG_e a^A_e."""
    for j in range(a_E.shape[1]):
        total = 0.0
        for e in range(a_E.shape[0]):
            total += g[e] * a_E[e, j]
        out[j] = total


@jit(inline=True)
def mix_values(g, v_E):
    """Eq. 11: v = sum_e g^CG_e v^C_e."""
    total = 0.0
    for e in range(v_E.shape[0]):
        total += g[e] * v_E[e]
    return total


# --- noise generator and executed action (Sec. 2.3.8) ------------------------


@jit(inline=True)
def noise_step(a_N, tau, epsilon, rng):
    """Eq. 23: a^N_t = a^N_{t-1} + tau (-a^N_{t-1} + n_t), n_t ~ U[-eps, eps]^J."""
    for j in range(a_N.shape[0]):
        n = epsilon * (2.0 * rng.random() - 1.0)
        a_N[j] += tau * (-a_N[j] + n)


@jit(inline=True)
def exploitation_level(t, u_prev, v, beta, M):
    """u_t = v for t <= M, else u_{t-1} - beta u_{t-1} (Sec. 2.3.8)."""
    if t <= M:
        return v
    return u_prev - beta * u_prev


@jit(inline=True)
def exploitation_steps(hp, agent, task, learning):
    """M of Sec. 2.3.8 for ``task``: hp.exploitation_steps; with the failure_exploration
    switch M (1 - phi_k), phi_k the task's running failure rate (D62); with the
    failure_clock switch, in learning trials, less the steps of the task's run of
    failure-ended trials (D71)."""
    M = float(hp.exploitation_steps)
    if hp.failure_exploration:
        M = hp.exploitation_steps * (1.0 - agent.failure_rate[task])
    if hp.failure_clock and learning:
        M = max(M - agent.failure_steps[task], 0.0)
    return M


@jit(inline=True)
def update_failure_steps(steps, cut_short, t, M):
    """D71 at the end of a learning trial of t steps: a trial ``cut_short`` (failed
    and ended by an event: the obstacle, the other target) adds t to its task's run (at
    most M); a success or a timeout ends the run."""
    if cut_short:
        return min(steps + t, float(M))
    return 0.0


@jit(inline=True)
def executed_action(a_A, a_N, u, centred, out):
    """The executed action, clipped to [0, 1].

    ``centred=False`` is eq. 7, a = u a^A + (1 - u) a^N (zero-mean noise);
    ``centred=True`` is docs/spec.md §3.2, a = a^A + (1 - u) a^N (noise centred on a^A).
    """
    for j in range(a_A.shape[0]):
        if centred:
            x = a_A[j] + (1.0 - u) * a_N[j]
        else:
            x = u * a_A[j] + (1.0 - u) * a_N[j]
        out[j] = min(max(x, 0.0), 1.0)


# --- critic: TD errors --------------------------------------------------------


@jit(inline=True)
def td_error(t, terminal, r, v_t, v_prev, gamma):
    """Eqs. 12-13: 0 at t = 0; r_t - v_{t-1} at t = T; else r_t + gamma v_t - v_{t-1}."""
    if t == 0:
        return 0.0
    if terminal:
        return r - v_prev
    return r + gamma * v_t - v_prev


# --- gating networks: learning ------------------------------------------------


@jit(inline=True)
def actor_likelihood(a, a_E, sigma2, scale, out):
    """Eq. 14: l^AG_e = exp(-||a_{t-1} - a^A_{e,t-1}||^2 / (2 sigma_AG^2)), the distance
    measured with ``scale[j]`` per squared entry (1: the actor's [0, 1] units; the squared
    span of joint j: the plant's units, D75)."""
    for e in range(a_E.shape[0]):
        sq = 0.0
        for j in range(a_E.shape[1]):
            sq += scale[j] * (a[j] - a_E[e, j]) ** 2
        out[e] = exp(-sq / (2.0 * sigma2))


@jit(inline=True)
def critic_likelihood(td_E, sigma2, out):
    """Eq. 19: l^CG_e = exp(-(delta^C_e)^2 / (2 sigma_CG^2))."""
    for e in range(td_E.shape[0]):
        out[e] = exp(-(td_E[e] ** 2) / (2.0 * sigma2))


@jit(inline=True)
def posterior(likelihood, g_prev, out):
    """Eqs. 15 and 20 (Bayes): h_e = l_e g_e / sum_e' l_e' g_e'.

    If every product underflows to 0 the evidence is void and h = g.
    """
    total = 0.0
    for e in range(g_prev.shape[0]):
        out[e] = likelihood[e] * g_prev[e]
        total += out[e]
    for e in range(g_prev.shape[0]):
        out[e] = out[e] / total if total > 0.0 else g_prev[e]


@jit(inline=True)
def gating_update(gating_row, rate, h, g_prev):
    """Eqs. 16 and 21: w_ek += rate (h_e - g_e) z_k, on the current task's row.

    ``rate`` is eta^AG delta_t for the actor (eq. 16) and eta^CG for the critic (eq. 21).
    """
    for e in range(gating_row.shape[0]):
        gating_row[e] += rate * (h[e] - g_prev[e])


@jit(inline=True)
def learning_responsibility(g, frozen, tie_rank, zeta, n_ranks, exclude_frozen, out):
    """Eq. 17: g^L_e = zeta^(-r_e) / sum_r zeta^(-r), ranks r_e >= ``n_ranks`` get 0.

    r_e is the rank of g_e in decreasing order (0 = highest); equal priors are
    ordered by ``tie_rank``.  Frozen experts (Sec. 2.3.7) get 0; with
    ``exclude_frozen`` they also leave the rank order (docs/spec.md §3.4).
    """
    n_experts = g.shape[0]
    n_ranked = 0
    for e in range(n_experts):
        out[e] = 0.0
        if not (exclude_frozen and frozen[e]):
            n_ranked += 1
    top = min(n_ranks, n_ranked)
    norm = 0.0
    for r in range(top):
        norm += zeta ** (-r)
    # ranks 0 .. top-1 by partial selection (O(E x ranks)): the expert of rank r is the
    # best of those ranked below the expert of rank r - 1 (priors, then tie_rank, order
    # the experts strictly); every other expert has rank >= n_ranks and g^L = 0
    # (a ranks before b: g_a > g_b, or g_a = g_b and tie_rank_a < tie_rank_b; written out
    # in place: a helper taking the arrays costs more than the comparisons)
    above = -1
    for r in range(top):
        best = -1
        for e in range(n_experts):
            if exclude_frozen and frozen[e]:
                continue
            if above >= 0 and not (
                g[above] > g[e] or (g[above] == g[e] and tie_rank[above] < tie_rank[e])
            ):
                continue  # not below the expert of rank r - 1
            if best < 0 or g[e] > g[best] or (g[e] == g[best] and tie_rank[e] < tie_rank[best]):
                best = e
        if not frozen[best]:
            out[best] = zeta ** (-r) / norm
        above = best


@jit(inline=True)
def freezes_for_others(learning_trials, failure_rate, learned_rate, after_trials, k):
    """Whether task ``k`` freezes its experts for the other tasks: it has had learning
    trials and counts as learned, phi_k <= ``learned_rate`` (D85), or it has had at least
    ``after_trials`` > 0 of them (D96)."""
    if learning_trials[k] == 0:
        return False
    if failure_rate[k] <= learned_rate:
        return True
    return after_trials > 0 and learning_trials[k] >= after_trials


@jit
def frozen_by_other_tasks(
    gating,
    learning_trials,
    failure_rate,
    learned_rate,
    after_trials,
    task,
    kappa,
    threshold,
    tmp,
    out,
):
    """Sec. 2.3.7 as docs/spec.md §3.4: frozen if the prior for another trained task
    > threshold, for each task that :func:`freezes_for_others` (D85, D96)."""
    out[:] = False
    for k in range(gating.shape[0]):
        if k == task or not freezes_for_others(
            learning_trials, failure_rate, learned_rate, after_trials, k
        ):
            continue
        prior(gating[k], kappa, tmp)
        for e in range(gating.shape[1]):
            if tmp[e] > threshold:
                out[e] = True


@jit
def frozen_by_current_task(g, threshold, out):
    """Sec. 2.3.7 read literally: frozen if the prior for the current task > threshold."""
    for e in range(g.shape[0]):
        out[e] = g[e] > threshold


@jit
def recruit_copy(W, b, gating, learning_trials, task, kappa, threshold, frozen, g, usage, tmp):
    """D37: if ``task``'s prior concentrates (> threshold) on an expert frozen for
    another task, copy that expert into the free expert least used by the other trained
    tasks and give the task's gating weight to the copy, which then learns.

    The frozen expert keeps serving its own task (no overwriting); the task keeps the
    skill it selected (transfer) and refines it on the copy.  ``W``, ``b`` are an actor's
    or critic's expert weights and biases, ``gating`` its gating weights (K, E), ``frozen``
    the trial's mask (Sec. 2.3.7, docs/spec.md §3.4).  Returns (source, copy), or (-1, -1).
    """
    prior(gating[task], kappa, g)
    best = 0
    for e in range(g.shape[0]):
        if g[e] > g[best]:
            best = e
    if not (frozen[best] and g[best] > threshold):
        return -1, -1
    usage[:] = 0.0
    for k in range(gating.shape[0]):
        if k == task or learning_trials[k] == 0:
            continue
        prior(gating[k], kappa, tmp)
        for e in range(g.shape[0]):
            usage[e] = max(usage[e], tmp[e])
    free = -1
    for e in range(g.shape[0]):
        if not frozen[e] and (free < 0 or usage[e] < usage[free]):
            free = e
    if free < 0:  # every expert is frozen: nothing can learn a copy
        return -1, -1
    # element by element (D92); feature-major weights: the expert is the second axis
    V, B = W.reshape(W.shape[0], W.shape[1], -1), b.reshape(b.shape[0], -1)  # J = 1: critic
    for j in range(V.shape[2]):
        for d in range(V.shape[0]):
            V[d, free, j] = V[d, best, j]
        B[free, j] = B[best, j]
    weight = gating[task, best]
    gating[task, best] = gating[task, free]
    gating[task, free] = weight
    return best, free


# --- experts: learning --------------------------------------------------------


@jit(inline=True)
def actor_expert_update(W_A, b_A, rate, g_L, a, a_E, index, value, nnz, learn_bias):
    """Eq. 18: w^A_ejd += eta^A delta_t g^L_e m_ejd, m_ejd = (a_j - a_ej) a_ej (1 - a_ej) f_d.

    ``rate`` is eta^A delta_t; all quantities but delta_t are those of t - 1.
    With ``learn_bias`` the bias learns by the same rule with f = 1 (docs/spec.md §3.1).
    """
    for e in range(b_A.shape[0]):
        if g_L[e] == 0.0:
            continue
        for j in range(b_A.shape[1]):
            c = rate * g_L[e] * (a[j] - a_E[e, j]) * a_E[e, j] * (1.0 - a_E[e, j])
            for k in range(nnz):
                W_A[index[k], e, j] += c * value[k]
            if learn_bias:
                b_A[e, j] += c


@jit(inline=True)
def critic_expert_update(W_C, b_C, eta, td_E, g_L, index, value, nnz, learn_bias):
    """Eq. 22: w^C_ed += eta^C delta^C_e g^LCG_e f_d (f of t - 1); bias with f = 1 if asked."""
    for e in range(b_C.shape[0]):
        if g_L[e] == 0.0:
            continue
        c = eta * td_E[e] * g_L[e]
        for k in range(nnz):
            W_C[index[k], e] += c * value[k]
        if learn_bias:
            b_C[e] += c


# --- one agent step -----------------------------------------------------------


@jit(inline=True)
def current_priors(agent, hp, task, g_A, g_C):
    """The actor and critic priors for ``task`` (learned gating or fixed per task)."""
    if hp.gating_learned:
        prior(agent.W_AG[task], hp.kappa, g_A)
        prior(agent.W_CG[task], hp.kappa, g_C)
    else:
        fixed_prior(agent.expert_of_task[task], g_A)
        fixed_prior(agent.expert_of_task[task], g_C)


@jit
def task_priors(agent, hp, task, g_A, g_C):
    """:func:`current_priors` as a compiled entry point (the public agent's ``priors``)."""
    current_priors(agent, hp, task, g_A, g_C)


@jit(inline=True)
def forward(agent, hp, grid, task, buf, cur):
    """Functioning at step t (row ``cur``): eq. 1 (unless the caller wrote f_t), priors,
    eqs. 4-6 and 10-11."""
    index, value, g_A, g_C = buf.index[cur], buf.value[cur], buf.g_A[cur], buf.g_C[cur]
    a_E, v_E = buf.a_E[cur], buf.v_E[cur]  # each row view once per step
    if not hp.external_features:
        buf.nnz[cur] = features(grid, buf.theta, buf.s, buf.window, buf.offsets, index, value)
    nnz = buf.nnz[cur]
    current_priors(agent, hp, task, g_A, g_C)
    expert_actions(agent.W_A, agent.b_A, index, value, nnz, a_E)
    mix_actions(g_A, a_E, buf.a_A)
    critic_values(agent.W_C, agent.b_C, index, value, nnz, v_E)
    buf.v_global[cur] = mix_values(g_C, v_E)


@jit(inline=True)
def learn(agent, hp, task, buf, prev, cur, delta):
    """All step-t updates from delta_t, delta^C_t (``buf.td_E``) and the t-1 quantities."""
    g_A, g_C, a_prev, a_E = buf.g_A[prev], buf.g_C[prev], buf.a[prev], buf.a_E[prev]
    if hp.gating_learned:
        actor_likelihood(a_prev, a_E, hp.sigma2_actor_gating, hp.gating_scale, buf.likelihood)
        posterior(buf.likelihood, g_A, buf.h_A[cur])  # eq. 15
        h = buf.h_A[cur] if hp.eq16_current_posterior else buf.h_A[prev]
        gating_update(agent.W_AG[task], hp.eta_actor_gating * delta, h, g_A)  # eq. 16
        critic_likelihood(buf.td_E, hp.sigma2_critic_gating, buf.likelihood)
        posterior(buf.likelihood, g_C, buf.h_C)  # eq. 20
        gating_update(agent.W_CG[task], hp.eta_critic_gating, buf.h_C, g_C)  # eq. 21
        if hp.freezing and not hp.freeze_scope_other_tasks:
            frozen_by_current_task(g_A, hp.freeze_threshold, buf.frozen_A)
            frozen_by_current_task(g_C, hp.freeze_threshold, buf.frozen_C)
        exclude = hp.freeze_scope_other_tasks
        tie_rank = agent.tie_rank[task]
        learning_responsibility(
            g_A, buf.frozen_A, tie_rank, hp.zeta, hp.learning_ranks, exclude, buf.g_LA
        )
        learning_responsibility(
            g_C, buf.frozen_C, tie_rank, hp.zeta, hp.learning_ranks, exclude, buf.g_LC
        )
    else:  # SIM/EXP: their one expert per task, at g^L = hp.baseline_rate (D38)
        for e in range(buf.g_LA.shape[0]):
            buf.g_LA[e] = hp.baseline_rate * g_A[e]
            buf.g_LC[e] = hp.baseline_rate * g_C[e]
    nnz, index, value = buf.nnz[prev], buf.index[prev], buf.value[prev]
    actor_expert_update(
        agent.W_A,
        agent.b_A,
        hp.eta_actor * delta,
        buf.g_LA,
        a_prev,
        a_E,
        index,
        value,
        nnz,
        hp.learn_actor_bias,
    )
    critic_expert_update(
        agent.W_C,
        agent.b_C,
        hp.eta_critic,
        buf.td_E,
        buf.g_LC,
        index,
        value,
        nnz,
        hp.learn_critic_bias,
    )


@jit(inline=True)
def begin_trial(agent, hp, task, learning, buf):
    """Trial start: freezing masks for the trial, noise reset, the learning trial counted."""
    buf.frozen_A[:] = False
    buf.frozen_C[:] = False
    buf.copied[:] = -1
    if hp.freezing and hp.freeze_scope_other_tasks:
        # other tasks' gating rows do not change during this trial (eq. 16 and 21
        # touch only the current task's row), so the masks hold for the whole trial.
        frozen_by_other_tasks(
            agent.W_AG,
            agent.learning_trials,
            agent.failure_rate,
            hp.freeze_failure_rate,
            hp.freeze_after_trials,
            task,
            hp.kappa,
            hp.freeze_threshold,
            buf.tmp,
            buf.frozen_A,
        )
        frozen_by_other_tasks(
            agent.W_CG,
            agent.learning_trials,
            agent.failure_rate,
            hp.freeze_failure_rate,
            hp.freeze_after_trials,
            task,
            hp.kappa,
            hp.freeze_threshold,
            buf.tmp,
            buf.frozen_C,
        )
    if learning:
        agent.learning_trials[task] += 1
    if hp.noise_reset:
        buf.a_N[:] = 0.0


@jit
def update_failure_rate(rate, failed, memory):
    """D39b: phi_k <- phi_k + lambda (failed - phi_k) at the end of a learning trial."""
    return rate + memory * ((1.0 if failed else 0.0) - rate)


@jit(inline=True)
def recruit_after_failure(agent, hp, task, buf):
    """D37 at the end of a failed learning trial of a task that fails most of its
    trials (D39b): a task whose prior concentrates on an expert frozen for another
    task learns from then on on a copy of it."""
    buf.copied[0], buf.copied[1] = recruit_copy(
        agent.W_A,
        agent.b_A,
        agent.W_AG,
        agent.learning_trials,
        task,
        hp.kappa,
        hp.freeze_threshold,
        buf.frozen_A,
        buf.likelihood,
        buf.usage,
        buf.tmp,
    )
    buf.copied[2], buf.copied[3] = recruit_copy(
        agent.W_C,
        agent.b_C,
        agent.W_CG,
        agent.learning_trials,
        task,
        hp.kappa,
        hp.freeze_threshold,
        buf.frozen_C,
        buf.likelihood,
        buf.usage,
        buf.tmp,
    )


STATUS_OK = 0
STATUS_NONFINITE_DELTA = 1
STATUS_NONFINITE_ACTION = 2
STATUS_NONFINITE_POSTURE = 3


class NumericalError(RuntimeError):
    """The agent produced NaN or inf; the message names where (lane, block, task, trial,
    step) and the quantity (:data:`NONFINITE_QUANTITY`)."""


#: status code -> the quantity that became NaN or inf (for error messages)
NONFINITE_QUANTITY = {
    STATUS_NONFINITE_DELTA: "TD error delta_t (eq. 12)",
    STATUS_NONFINITE_ACTION: "actor action a^A_t (eq. 6)",
    STATUS_NONFINITE_POSTURE: "posture s_t (after the executed action a_{t-1})",
}


@jit(nrt=False)  # D86: compiled once and called by every trial loop, not inlined into each
def agent_start(agent, hp, grid, task, learning, buf, rng_agent):
    """Step 0 of a trial on the posture in ``buf.theta``: the first action into ``buf.a[0]``.

    Returns u_0.
    """
    begin_trial(agent, hp, task, learning, buf)
    forward(agent, hp, grid, task, buf, 0)
    for e in range(buf.g_A.shape[1]):  # h_0 = g_0: no evidence yet
        buf.h_A[0, e] = buf.g_A[0, e]
    buf.delta[0] = 0.0  # eqs. 12-13: delta_0 = 0
    buf.td_E[:] = 0.0
    noise_step(buf.a_N, hp.tau, hp.epsilon, rng_agent)
    executed_action(buf.a_A, buf.a_N, hp.v, hp.centred_noise, buf.a[0])
    return hp.v


@jit(nrt=False)  # D86, as agent_start
def agent_step(agent, hp, grid, task, learning, buf, rng_agent, t, cur, r, ended, timed_out, u):
    """Step t >= 1, after the plant executed ``buf.a[1 - cur]`` and ``buf.theta`` holds s_t.

    ``ended``: the trial ended by an event (target or any touch), so v_T = 0
    and no forward pass is needed; ``timed_out``: t = T'.  Computes delta_t
    (eqs. 12-13), learns (if ``learning``) and, unless the trial is over, writes
    the next action into ``buf.a[cur]``.  Returns (status, u_t).
    """
    prev = 1 - cur
    for j in range(buf.theta.shape[0]):  # a non-finite a_{t-1} (or plant) would empty eq. 1
        if not math.isfinite(buf.theta[j]):
            return STATUS_NONFINITE_POSTURE, u
    terminal = ended or (timed_out and not hp.bootstrap_timeout)  # eqs. 12-13: v_T = 0
    if not ended:
        forward(agent, hp, grid, task, buf, cur)
    delta = td_error(t, terminal, r, buf.v_global[cur], buf.v_global[prev], hp.gamma)  # eq. 12
    buf.delta[0] = delta
    for e in range(buf.td_E.shape[0]):  # eq. 13
        buf.td_E[e] = td_error(t, terminal, r, buf.v_E[cur, e], buf.v_E[prev, e], hp.gamma)
    if not math.isfinite(delta):
        return STATUS_NONFINITE_DELTA, u
    for j in range(buf.a_A.shape[0]):
        if not math.isfinite(buf.a_A[j]):
            return STATUS_NONFINITE_ACTION, u
    if learning:
        learn(agent, hp, task, buf, prev, cur, delta)
        if ended or timed_out:
            # failed: a timeout, or an end without reward (the iCub's obstacle, other target)
            failed = timed_out if not ended else r <= 0.0
            agent.failure_rate[task] = update_failure_rate(
                agent.failure_rate[task], failed, hp.failure_memory
            )
            if hp.failure_clock:
                agent.failure_steps[task] = update_failure_steps(
                    agent.failure_steps[task], ended and failed, t, hp.exploitation_steps
                )
            if (
                hp.recruit_copy
                and hp.freezing
                and failed
                and agent.failure_rate[task] > hp.recruit_failure_rate
            ):
                recruit_after_failure(agent, hp, task, buf)
    if not (ended or timed_out):
        u = exploitation_level(t, u, hp.v, hp.beta, exploitation_steps(hp, agent, task, learning))
        noise_step(buf.a_N, hp.tau, hp.epsilon, rng_agent)
        executed_action(buf.a_A, buf.a_N, u, hp.centred_noise, buf.a[cur])
    return STATUS_OK, u
