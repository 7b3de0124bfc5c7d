"""Where a compiled planar lane-step goes: per-part microseconds (E = 10 and E = 30).

    python benchmarks/profile_step.py [--json]

A TERL lane of the `similar` test learns task C for a few trials; then, on the buffers of
its last step, each part of one step runs alone in a compiled loop (``REPS`` calls) and
its time per call is reported:

* ``features``: eq. 1 (window, exps, normalisation);
* ``forward``: priors (eqs. 2-3, 8-9) and the expert outputs and mixes (eqs. 4-6, 10-11);
* ``td``: eqs. 12-13 for the global and the E expert TD errors;
* ``gating``: likelihoods, posteriors and gating updates (eqs. 14-16, 19-21);
* ``ranking``: eq. 17's learning responsibilities, actor and critic;
* ``updates``: eqs. 18 and 22 (the experts that learn);
* ``arm``: eq. 24-25's RK4 step and the reach test;
* ``noise``: eq. 23 and the executed action.

``whole_step`` is the lane's measured time per step (``Lane.trials``); ``bookkeeping`` =
whole - the sum of the parts (the loop, views, records, the finiteness checks).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from terl import make_config
from terl._jit import jit
from terl.envs.planar_arm import arm_step, target_reached
from terl.experiments.lane import Lane
from terl.kernel.equations import (
    actor_expert_update,
    actor_likelihood,
    critic_expert_update,
    critic_likelihood,
    critic_values,
    current_priors,
    executed_action,
    expert_actions,
    gating_update,
    learning_responsibility,
    mix_actions,
    mix_values,
    noise_step,
    posterior,
    td_error,
)
from terl.kernel.features import features

REPS = 20000
TRIALS = 60


@jit(nrt=False)
def _features(reps, grid, buf):
    n = 0
    for _ in range(reps):
        n += features(grid, buf.theta, buf.s, buf.window, buf.offsets, buf.index[0], buf.value[0])
    return n


@jit(nrt=False)
def _forward(reps, agent, hp, task, buf):
    total = 0.0
    for _ in range(reps):
        nnz = buf.nnz[0]
        current_priors(agent, hp, task, buf.g_A[0], buf.g_C[0])
        expert_actions(agent.W_A, agent.b_A, buf.index[0], buf.value[0], nnz, buf.a_E[0])
        mix_actions(buf.g_A[0], buf.a_E[0], buf.a_A)
        critic_values(agent.W_C, agent.b_C, buf.index[0], buf.value[0], nnz, buf.v_E[0])
        total += mix_values(buf.g_C[0], buf.v_E[0])
    return total


@jit(nrt=False)
def _td(reps, hp, buf):
    total = 0.0
    for _ in range(reps):
        total += td_error(5, False, 0.0, buf.v_global[0], buf.v_global[1], hp.gamma)
        for e in range(buf.td_E.shape[0]):
            buf.td_E[e] = td_error(5, False, 0.0, buf.v_E[0, e], buf.v_E[1, e], hp.gamma)
    return total


@jit(nrt=False)
def _gating(reps, agent, hp, task, buf):
    for _ in range(reps):
        actor_likelihood(
            buf.a[1], buf.a_E[1], hp.sigma2_actor_gating, hp.gating_scale, buf.likelihood
        )
        posterior(buf.likelihood, buf.g_A[1], buf.h_A[0])
        gating_update(agent.W_AG[task], 0.0, buf.h_A[0], buf.g_A[1])
        critic_likelihood(buf.td_E, hp.sigma2_critic_gating, buf.likelihood)
        posterior(buf.likelihood, buf.g_C[1], buf.h_C)
        gating_update(agent.W_CG[task], 0.0, buf.h_C, buf.g_C[1])


@jit(nrt=False)
def _ranking(reps, agent, hp, task, buf):
    for _ in range(reps):
        learning_responsibility(
            buf.g_A[1],
            buf.frozen_A,
            agent.tie_rank[task],
            hp.zeta,
            hp.learning_ranks,
            True,
            buf.g_LA,
        )
        learning_responsibility(
            buf.g_C[1],
            buf.frozen_C,
            agent.tie_rank[task],
            hp.zeta,
            hp.learning_ranks,
            True,
            buf.g_LC,
        )


@jit(nrt=False)
def _updates(reps, agent, hp, buf):
    nnz = buf.nnz[1]
    for _ in range(reps):
        actor_expert_update(
            agent.W_A,
            agent.b_A,
            1e-12,
            buf.g_LA,
            buf.a[1],
            buf.a_E[1],
            buf.index[1],
            buf.value[1],
            nnz,
            hp.learn_actor_bias,
        )
        critic_expert_update(
            agent.W_C,
            agent.b_C,
            1e-12,
            buf.td_E,
            buf.g_LC,
            buf.index[1],
            buf.value[1],
            nnz,
            hp.learn_critic_bias,
        )


@jit(nrt=False)
def _arm(reps, arm, theta, target):
    s, e, ds, de = theta[0], theta[1], 0.0, 0.0
    hits = 0
    for _ in range(reps):
        s2, e2, ds, de = arm_step(arm, s, e, ds, de, 0.5, 0.5)
        hits += target_reached(arm, s2, e2, target[0], target[1], 0.03)
    return hits


@jit(nrt=False)
def _noise(reps, hp, buf, rng):
    for _ in range(reps):
        noise_step(buf.a_N, hp.tau, hp.epsilon, rng)
        executed_action(buf.a_A, buf.a_N, 0.5, hp.centred_noise, buf.a[0])


def timed(function, *args) -> float:
    function(10, *args)  # compile / warm
    start = time.perf_counter()
    function(REPS, *args)
    return 1e6 * (time.perf_counter() - start) / REPS


def profile(n_experts: int) -> dict:
    config = make_config(
        "similar", seeds=[0], models=["TERL"], overrides=[f"agent.n_experts={n_experts}"]
    )
    lane = Lane(config, "TERL", 0)
    tasks = np.zeros(TRIALS, np.int64)
    lane.trials(tasks[:3], True)  # warm-up
    start = time.perf_counter()
    out = lane.trials(tasks, True)
    whole = 1e6 * (time.perf_counter() - start) / out["steps"].sum()
    agent, hp, buf, grid = lane.agent, lane.hp, lane.buf, lane.grid
    buf.index[1], buf.value[1], buf.nnz[1] = buf.index[0], buf.value[0], buf.nnz[0]
    buf.g_LA[:] = 0.0
    buf.g_LA[:4] = 0.25
    buf.g_LC[:] = buf.g_LA
    parts = {
        "features": timed(_features, grid, buf),
        "forward": timed(_forward, agent, hp, 0, buf),
        "td": timed(_td, hp, buf),
        "gating": timed(_gating, agent, hp, 0, buf),
        "ranking": timed(_ranking, agent, hp, 0, buf),
        "updates": timed(_updates, agent, hp, buf),
        "arm": timed(_arm, lane.plant.arm, buf.theta.copy(), lane.plant.targets[0]),
        "noise": timed(_noise, hp, buf, np.random.default_rng(0)),
    }
    result = {k: round(v, 3) for k, v in parts.items()}
    result["whole_step"] = round(whole, 3)
    result["bookkeeping"] = round(whole - sum(parts.values()), 3)
    result["nnz"] = int(buf.nnz[0])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    results = {f"E{e}": profile(e) for e in (10, 30)}
    if args.json:
        print(json.dumps(results))
        return
    keys = list(results["E10"])
    print(f"{'us per step':>14} " + " ".join(f"{k:>11}" for k in keys))
    for name, row in results.items():
        print(f"{name:>14} " + " ".join(f"{row[k]:>11}" for k in keys))


if __name__ == "__main__":
    main()
