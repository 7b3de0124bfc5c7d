"""Cost of the 3D experiment: µs per 10 ms control step, physics vs agent, and the
projected wall time of the full 10-seed run (`terl run icub`: B 5000 -> C 5000,
TERL and EXP) on this machine.

    python benchmarks/icub.py [--json] [--trials 300]

Physics = MuJoCo's 5 sub-steps, kinematics and the touch check
(:meth:`ICubScene.step`) under the actions the agent issues; agent = the rest
of a lane's step (the compiled TERL step with 8^4 truncated features, and the
Python loop around it). The projection assumes every trial of the full run is
as long as the first ``--trials`` trials of task B (an upper bound: trials
shorten with learning).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def measure(model: str, trials: int) -> dict:
    from terl import make_config
    from terl.experiments.lane import Lane, lane_trial_count

    config = make_config("icub", seeds=[0], models=[model])
    lane = Lane(config, model, 0)
    lane.trials(np.zeros(2, np.int64), True)  # warm-up (compilation cache)
    scene = lane.plant.scene
    physics = [0.0]
    step = scene.step

    def timed_step(action):
        start = time.perf_counter()
        result = step(action)
        physics[0] += time.perf_counter() - start
        return result

    scene.step = timed_step
    start = time.perf_counter()
    out = lane.trials(np.zeros(trials, np.int64), True)
    total = time.perf_counter() - start
    steps = int(out["steps"].sum())
    return {"us_per_step": 1e6 * total / steps, "physics_us": 1e6 * physics[0] / steps,
            "agent_us": 1e6 * (total - physics[0]) / steps, "steps_per_trial": steps / trials,
            "trials_per_lane": lane_trial_count(config)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--trials", type=int, default=300)
    args = parser.parse_args()
    from terl.experiments.runner import default_workers

    result = {model: measure(model, args.trials) for model in ("TERL", "EXP")}
    workers = default_workers()
    lane_seconds = sum(10 * r["us_per_step"] * 1e-6 * r["steps_per_trial"] * r["trials_per_lane"]
                       for r in result.values())
    result["projected_full_run_min"] = lane_seconds / workers / 60
    result["workers"] = workers
    if args.json:
        print(json.dumps(result))
        return
    for model in ("TERL", "EXP"):
        r = result[model]
        print(f"{model:>5}: {r['us_per_step']:6.1f} us/step = physics {r['physics_us']:5.1f} + "
              f"agent {r['agent_us']:5.1f}; {r['steps_per_trial']:.0f} steps/trial over the "
              f"first {args.trials} trials")
    print(f"projected full 10-seed run: <= {result['projected_full_run_min']:.0f} min on "
          f"{workers} cores")


if __name__ == "__main__":
    main()
