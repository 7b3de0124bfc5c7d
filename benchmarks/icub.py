"""Cost of the 3D experiment: µs per 10 ms control step, physics vs agent, against the planar
step measured in the same run, and the projected wall time of the full 10-seed run
(`terl run icub`: B 5000 -> C 5000, TERL and EXP) on this machine.

    python benchmarks/icub.py [--json] [--trials 300]

Whole step = a lane's compiled iCub loop (:mod:`terl.engine.icub`) over its first
``--trials`` trials of task B, per control step.  Physics = the compiled control step
alone (:func:`terl.envs.icub.scene_step`: MuJoCo's 5 sub-steps through its C library,
the kinematics and the touch check) under smoothly varying actions, per step; agent =
whole - physics.  Planar = one TERL lane of the default `similar` test (E = 10), per
step.  The projection assumes every trial of the full run is as long as the first
``--trials`` trials of task B.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from throughput import lane_steps_per_second

from terl._jit import jit
from terl.envs.icub import ICubScene, scene_step


@jit(nrt=False)
def physics_loop(api, plant, n, theta, action):
    """``n`` compiled control steps under smoothly varying actions; returns the touches."""
    touches = 0
    for i in range(n):
        for j in range(4):
            action[j] = 0.5 + 0.4 * np.sin(0.01 * i + j)
        touches += scene_step(api, plant, action, theta) >= 0
    return touches


def whole_step(model: str, trials: int) -> dict:
    from terl import make_config
    from terl.experiments.lane import Lane, lane_trial_count

    config = make_config("icub", seeds=[0], models=[model])
    lane = Lane(config, model, 0)
    lane.trials(np.zeros(2, np.int64), True)  # warm-up (compilation cache)
    start = time.perf_counter()
    out = lane.trials(np.zeros(trials, np.int64), True)
    total = time.perf_counter() - start
    steps = int(out["steps"].sum())
    return {
        "us_per_step": 1e6 * total / steps,
        "steps_per_trial": steps / trials,
        "trials_per_lane": lane_trial_count(config),
    }


def physics_step(steps: int = 20000) -> float:
    from terl import make_config

    scene = ICubScene(make_config("icub").icub)
    theta, action = np.zeros(4), np.zeros(4)
    scene.reset()
    physics_loop(scene.api, scene.plant, 10, theta, action)  # compile
    scene.reset()
    start = time.perf_counter()
    physics_loop(scene.api, scene.plant, steps, theta, action)
    return 1e6 * (time.perf_counter() - start) / steps


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--trials", type=int, default=300)
    args = parser.parse_args()
    from terl.experiments.runner import default_workers

    physics = physics_step()
    result = {model: whole_step(model, args.trials) for model in ("TERL", "EXP")}
    for r in result.values():
        r["physics_us"], r["agent_us"] = physics, r["us_per_step"] - physics
    result["planar_us_per_step"] = 1e6 / lane_steps_per_second(10)
    result["terl_over_planar"] = result["TERL"]["us_per_step"] / result["planar_us_per_step"]
    workers = default_workers()
    lane_seconds = sum(
        10 * r["us_per_step"] * 1e-6 * r["steps_per_trial"] * r["trials_per_lane"]
        for r in (result["TERL"], result["EXP"])
    )
    result["projected_full_run_min"] = lane_seconds / workers / 60
    result["workers"] = workers
    if args.json:
        print(json.dumps(result))
        return
    for model in ("TERL", "EXP"):
        r = result[model]
        print(
            f"{model:>5}: {r['us_per_step']:6.1f} us/step = physics {r['physics_us']:5.1f} + "
            f"agent {r['agent_us']:5.1f}; {r['steps_per_trial']:.0f} steps/trial over the "
            f"first {args.trials} trials"
        )
    print(
        f"planar TERL step (E = 10): {result['planar_us_per_step']:.1f} us; iCub TERL / planar "
        f"= {result['terl_over_planar']:.1f}x"
    )
    print(
        f"projected full 10-seed run: {result['projected_full_run_min']:.0f} min on "
        f"{workers} cores (if every trial were as long as the first {args.trials})"
    )


if __name__ == "__main__":
    main()
