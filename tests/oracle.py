"""Independent reference ("oracle") of the TERL agent and the planar 2-DoF arm.

Transcribed from the paper (eqs. 1-25), docs/spec.md §1-§4 and docs/decisions.md D1-D12.
Plain, slow, dense NumPy; every quantity recomputed from its equation.
"""

import numpy as np


# ----------------------------------------------------------------------------- plant
def _H_c(arm, theta, dtheta):
    """Inertia matrix H and velocity (Coriolis/centripetal) vector c of eq. 24 as printed."""
    m = arm["M_e"] * arm["L_s"] * arm["S_e"]  # M_e L_s S_e
    ce, se = np.cos(theta[1]), np.sin(theta[1])
    Is, Ie = arm["I_s"], arm["I_e"]
    H = np.array(
        [[Is + Ie + 2 * m * ce + arm["M_e"] * arm["L_s"] ** 2, Ie + m * ce], [Ie + m * ce, Ie]]
    )
    c = np.array(
        [
            -m * (2 * dtheta[0] + dtheta[1]) * dtheta[1] * se,  # eq. 24, q_s velocity term
            m * dtheta[0] ** 2 * se,
        ]
    )  # eq. 24, q_e velocity term
    return H, c


def eq24_torques(arm, theta, dtheta, ddtheta):
    """eq. 24 in its printed forward form: q = H ddtheta + c + B dtheta."""
    theta, dtheta, ddtheta = (np.asarray(x, float) for x in (theta, dtheta, ddtheta))
    H, c = _H_c(arm, theta, dtheta)
    B = np.array([arm["B_s"], arm["B_e"]])
    return H @ ddtheta + c + B * dtheta  # eq. 24


def accelerations(arm, theta, dtheta, q):
    """eq. 24 solved for ddtheta: H ddtheta = q - c - B dtheta."""
    theta, dtheta, q = (np.asarray(x, float) for x in (theta, dtheta, q))
    H, c = _H_c(arm, theta, dtheta)
    B = np.array([arm["B_s"], arm["B_e"]])
    return np.linalg.solve(H, q - c - B * dtheta)  # eq. 24


def _limits(arm):
    return (
        np.array([arm["shoulder_min"], arm["elbow_min"]]),
        np.array([arm["shoulder_max"], arm["elbow_max"]]),
    )


def arm_step(arm, theta, dtheta, action):
    """One control step: desired posture from the action, one RK4 step with PD inside, joint limits."""
    lo, hi = _limits(arm)
    des = lo + np.clip(np.asarray(action, float), 0.0, 1.0) * (
        hi - lo
    )  # docs/spec.md §1 action -> desired angles

    def deriv(th, dth):
        q = arm["K_p"] * (des - th) - arm["K_d"] * dth  # eq. 25, every RK4 sub-stage
        return dth, accelerations(arm, th, dth, q)  # eq. 24

    th, dth, dt = np.asarray(theta, float), np.asarray(dtheta, float), arm["dt"]
    k1 = deriv(th, dth)
    k2 = deriv(th + 0.5 * dt * k1[0], dth + 0.5 * dt * k1[1])
    k3 = deriv(th + 0.5 * dt * k2[0], dth + 0.5 * dt * k2[1])
    k4 = deriv(th + dt * k3[0], dth + dt * k3[1])
    th = th + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    dth = dth + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    low, high = th < lo, th > hi  # docs/spec.md §1 joint limits
    th = np.where(low, lo, np.where(high, hi, th))
    dth = np.where(low, np.maximum(dth, 0.0), np.where(high, np.minimum(dth, 0.0), dth))
    return th, dth


def hand(arm, theta):
    """Forward kinematics, shoulder at the origin."""
    s, e = theta[0], theta[0] + theta[1]
    return np.array(
        [
            arm["L_s"] * np.cos(s) + arm["L_e"] * np.cos(e),
            arm["L_s"] * np.sin(s) + arm["L_e"] * np.sin(e),
        ]
    )


def _on_target(arm, theta, target, radius):
    x, y = hand(arm, theta)
    return (x - target[0]) ** 2 + (y - target[1]) ** 2 <= radius**2


def run_trial(agent, arm, target, radius, timeout, task, learning, rng_env):
    lo, hi = _limits(arm)
    while True:  # start posture, resampled on target
        ts = lo[0] + rng_env.random() * (hi[0] - lo[0])
        te = lo[1] + rng_env.random() * (hi[1] - lo[1])
        theta = np.array([ts, te])
        if not _on_target(arm, theta, target, radius):
            break
    dtheta = np.zeros(2)
    a = agent.start(theta, task, learning)
    for t in range(1, timeout + 1):
        theta, dtheta = arm_step(arm, theta, dtheta, a)
        reached = _on_target(arm, theta, target, radius)
        a = agent.step(theta, 1.0 if reached else 0.0, ended=reached, timed_out=(t == timeout))
        if reached:
            return t, 1.0, "target"
    return timeout, 0.0, "timeout"


# ----------------------------------------------------------------------------- agent pieces
def features(theta, grid):
    """eq. 1, dense, in degrees, unsquared distance, truncated (D12)."""
    lo, hi, n = np.degrees(grid["low"]), np.degrees(grid["high"]), grid["n_per_dim"]
    axes = [lo[i] + np.arange(n) * (hi[i] - lo[i]) / (n - 1) for i in range(len(lo))]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(lo))  # dim 0 slowest
    dist = np.sqrt(((np.degrees(np.asarray(theta, float)) - centres) ** 2).sum(1))
    u = np.exp(-(dist - dist.min()) / grid["sigma2"])  # eq. 1 numerator, shifted
    u[u < grid["tolerance"]] = 0.0
    return u / u.sum()  # eq. 1


def softmax_prior(w_row, kappa):
    """eqs. 2-3 (and 8-9): p = W z = W[task]; g = softmax(p / kappa), shifted by the max."""
    x = np.asarray(w_row, float) / kappa
    e = np.exp(x - x.max())
    return e / e.sum()


def posterior(lik, prior):
    """eqs. 15 / 20 (D10: fall back to the prior when the sum is exactly 0)."""
    num = lik * prior
    s = num.sum()
    return prior.copy() if s == 0.0 else num / s


def learning_responsibility(g, frozen, tie_rank, zeta, ranks, exclude_frozen):
    """eq. 17 with D6-D7: ranks by decreasing g, ties by tie_rank; top `ranks` learn."""
    order = np.lexsort((tie_rank, -g))  # primary -g, then tie_rank
    if exclude_frozen:
        order = order[~frozen[order]]
    n_r = min(ranks, len(order))
    norm = sum(zeta**-r for r in range(n_r))
    gl = np.zeros(len(g))
    for r, e in enumerate(order[:n_r]):
        if not frozen[e]:
            gl[e] = zeta**-r / norm  # eq. 17
    return gl


def sigmoid(p):
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-p))  # eq. 5


# ----------------------------------------------------------------------------- agent
class OracleAgent:
    def __init__(self, model, agent, n_tasks, grid, params, rng):
        self.model, self.c, self.K, self.grid, self.rng = model, dict(agent), n_tasks, grid, rng
        self.gated = model in ("TERL", "TERLs")
        for k in ("W_A", "b_A", "W_C", "b_C", "W_AG", "W_CG", "tie_rank"):
            setattr(self, k, np.array(params[k], dtype=int if k == "tie_rank" else float))
        self.E, self.J = self.W_A.shape[0], self.W_A.shape[1]
        self.learning_trials = np.zeros(n_tasks, int)  # learning trials per task so far
        self.failure_rate = np.zeros(n_tasks)  # D39b: phi_k = 0
        self.failure_run = np.zeros(n_tasks)  # D71: no run yet
        self.aN = np.zeros(self.J)
        # D75: eq. 14's distance in [0, 1] action units, or in radians of desired angle,
        # the joint box the actions map onto (docs/spec.md §1)
        self.span2 = (
            np.ones(self.J)
            if self.c["gating_distance"] == "unit"
            else (grid["high"] - grid["low"]) ** 2
        )
        self.record = {}

    def priors(self, task):
        if self.gated:
            return (
                softmax_prior(self.W_AG[task], self.c["kappa"]),  # eqs. 2-3
                softmax_prior(self.W_CG[task], self.c["kappa"]),
            )  # eqs. 8-9
        g = np.ones(1) if self.model == "SIM" else np.eye(self.E)[task]  # fixed priors (SIM / EXP)
        return g.copy(), g.copy()

    def _forward(self, theta):
        f = features(theta, self.grid)  # eq. 1
        gA, gC = self.priors(self.task)
        aE = sigmoid(np.einsum("ejd,d->ej", self.W_A, f) + self.b_A)  # eqs. 4-5
        aA = gA @ aE  # eq. 6
        vE = self.W_C @ f + self.b_C  # eq. 10
        v = float(gC @ vE)  # eq. 11
        return dict(f=f, g_A=gA, g_C=gC, a_E=aE, a_A=aA, v_E=vE, v=v)

    def _act(self, aA):
        c = self.c
        n = np.array([c["epsilon"] * (2 * self.rng.random() - 1) for _ in range(self.J)])
        self.aN = self.aN + c["tau"] * (-self.aN + n)  # eq. 23
        if c["noise"] == "centred":
            a = aA + (1 - self.u) * self.aN  # docs/spec.md §3.2
        else:
            a = self.u * aA + (1 - self.u) * self.aN  # eq. 7
        return np.clip(a, 0.0, 1.0)  # D5: executed = clipped

    def start(self, theta, task, learning):
        c = self.c
        self.task, self.learning, self.t = task, learning, 0
        self.frozen_A, self.frozen_C = np.zeros(self.E, bool), np.zeros(self.E, bool)
        if self.gated and c["freeze_scope"] == "other_tasks":  # docs/spec.md §3.4, D8
            for k in range(self.K):
                # D85: only a task that counts as learned (phi_k at most the rate) freezes;
                # D96: or one with at least freeze_after_trials (> 0) learning trials
                n = self.learning_trials[k]
                learned = self.failure_rate[k] <= c["freeze_failure_rate"]
                long_enough = 0 < c["freeze_after_trials"] <= n
                if k != task and n > 0 and (learned or long_enough):
                    gA, gC = self.priors(k)
                    self.frozen_A |= gA > c["freeze_threshold"]
                    self.frozen_C |= gC > c["freeze_threshold"]
        if learning:
            self.learning_trials[task] += 1
        if c["noise_reset"]:
            self.aN = np.zeros(self.J)  # D4
        fw = self._forward(theta)
        self.h_A_prev = fw["g_A"].copy()  # D2: h_0 = g_0
        self.u = c["v"]  # D3: u_0 = v
        a = self._act(fw["a_A"])
        self.record = dict(
            fw,
            a=a.copy(),
            delta=0.0,
            td_E=np.zeros(self.E),
            h_A=None,
            h_C=None,
            g_LA=None,
            g_LC=None,
            u=self.u,
        )  # eqs. 12-13: delta_0 = 0
        return a.copy()

    def _recruit(self, W, b, WG, frozen):
        """D37: a task settled (prior > threshold) on an expert frozen for another task
        learns on a copy of it in the free expert least used by the other trained tasks."""
        g = softmax_prior(WG[self.task], self.c["kappa"])
        best = int(np.argmax(g))
        if not (frozen[best] and g[best] > self.c["freeze_threshold"]):
            return
        others = [
            softmax_prior(WG[k], self.c["kappa"])
            for k in range(self.K)
            if k != self.task and self.learning_trials[k] > 0
        ]
        usage = np.max(others, axis=0) if others else np.zeros(self.E)
        free = [e for e in range(self.E) if not frozen[e]]
        if not free:
            return
        dst = min(free, key=lambda e: (usage[e], e))
        W[dst], b[dst] = W[best].copy(), b[best].copy()
        WG[self.task, [best, dst]] = WG[self.task, [dst, best]]
        self.copied.append((best, dst))

    def step(self, theta, r, ended, timed_out):
        c, prev = self.c, self.record
        self.t += 1
        terminal = ended or (timed_out and not c["bootstrap_timeout"])
        fw = {k: prev[k] for k in ("f", "g_A", "g_C", "a_E", "a_A", "v_E", "v")}
        if not ended:
            fw = self._forward(theta)  # D1: weights as they stand
        if terminal:
            delta = r - prev["v"]  # eq. 12, t = T
            td_E = r - prev["v_E"]  # eq. 13, t = T
        else:
            delta = r + c["gamma"] * fw["v"] - prev["v"]  # eq. 12
            td_E = r + c["gamma"] * fw["v_E"] - prev["v_E"]  # eq. 13
        hA = hC = gLA = gLC = None
        if self.learning:
            f1, gA1, gC1, aE1, a1 = prev["f"], prev["g_A"], prev["g_C"], prev["a_E"], prev["a"]
            if self.gated:
                lA = np.exp(
                    -(self.span2 * (a1 - aE1) ** 2).sum(1) / (2 * c["sigma2_actor_gating"])
                )  # eq. 14
                hA = posterior(lA, gA1)  # eq. 15
                h16 = hA if c["eq16_posterior"] == "h_t" else self.h_A_prev
                self.W_AG[self.task] += c["eta_actor_gating"] * delta * (h16 - gA1)  # eq. 16
                self.h_A_prev = hA
                lC = np.exp(-(td_E**2) / (2 * c["sigma2_critic_gating"]))  # eq. 19
                hC = posterior(lC, gC1)  # eq. 20
                self.W_CG[self.task] += c["eta_critic_gating"] * (hC - gC1)  # eq. 21
                if c["freeze_scope"] == "current_task":  # Sec. 2.3.7 literal
                    self.frozen_A = gA1 > c["freeze_threshold"]
                    self.frozen_C = gC1 > c["freeze_threshold"]
                excl = c["freeze_scope"] == "other_tasks"
                tie = self.tie_rank[self.task]
                gLA = learning_responsibility(
                    gA1, self.frozen_A, tie, c["zeta"], c["learning_ranks"], excl
                )  # eq. 17
                gLC = learning_responsibility(
                    gC1, self.frozen_C, tie, c["zeta"], c["learning_ranks"], excl
                )  # eq. 17
            else:  # SIM / EXP: fixed prior
                share = (
                    1.0
                    if c["baseline_rate"] == "one"
                    else 1.0 / sum(c["zeta"] ** -r for r in range(c["learning_ranks"]))
                )  # D38
                gLA, gLC = share * gA1, share * gC1
            m = (a1[None, :] - aE1) * aE1 * (1 - aE1)  # eq. 18, m_{ej}
            step_A = c["eta_actor"] * delta * gLA[:, None] * m  # (E, J)
            self.W_A += step_A[:, :, None] * f1[None, None, :]  # eq. 18
            if c["learn_actor_bias"]:
                self.b_A += step_A  # eq. 18, feature 1 (docs/spec.md §3.1)
            step_C = c["eta_critic"] * td_E * gLC  # (E,)
            self.W_C += step_C[:, None] * f1[None, :]  # eq. 22
            if c["learn_critic_bias"]:
                self.b_C += step_C  # eq. 22, feature 1
        failed = timed_out if not ended else r <= 0  # D37: a failed trial
        self.copied = []
        if self.learning and (ended or timed_out):
            phi = self.failure_rate[self.task]
            phi = phi + c["failure_memory"] * (float(failed) - phi)  # D39b
            self.failure_rate[self.task] = phi
            if c.get("failure_clock"):  # D71
                run = self.failure_run[self.task] + self.t if ended and r <= 0 else 0.0
                self.failure_run[self.task] = min(run, c["exploitation_steps"])
            if self.gated and c["recruit_copy"] and failed and phi > c["recruit_failure_rate"]:
                self._recruit(self.W_A, self.b_A, self.W_AG, self.frozen_A)
                self._recruit(self.W_C, self.b_C, self.W_CG, self.frozen_C)
        a = None
        if not (ended or timed_out):
            M = c["exploitation_steps"]
            if c.get("failure_exploration"):
                M = M * (1 - self.failure_rate[self.task])  # D62: M (1 - phi_k)
            if c.get("failure_clock") and self.learning:  # D71: the run's
                M = max(M - self.failure_run[self.task], 0)  # steps already spent
            self.u = c["v"] if self.t <= M else self.u * (1 - c["beta"])  # Sec. 2.3.8
            a = self._act(fw["a_A"])
        self.record = dict(
            fw,
            a=None if a is None else a.copy(),
            delta=float(delta),
            td_E=np.array(td_E, float),
            h_A=hA,
            h_C=hC,
            g_LA=gLA,
            g_LC=gLC,
            u=self.u,
        )
        return None if a is None else a.copy()
