"""D82's six Meta-World goals, computed from its rule (the goals' geometry and a scripted
controller only), with the table of distances it rests on.

Fails (exit 1) if the rule's output is not the committed ``terl.config.METAWORLD_GOALS``
(for ``--mt1-seed 0``).  Needs Meta-World (``pip install 'terl[metaworld]'``).

    python tools/metaworld_goals.py [--task reach-v3] [--mt1-seed 0]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from terl.analysis.transfer_geometry import REACH_RADIUS, derive_reach_goals
from terl.config import METAWORLD_GOALS
from terl.envs.metaworld_reach import MetaWorldReachEnv, goal_positions

#: a goal is admissible when the scripted controller reaches it within this many steps
SCRIPTED_LIMIT = 60


def scripted_steps(env: MetaWorldReachEnv, name: str) -> int | None:
    """Steps a proportional controller (move = clip((goal - tcp) / 1 cm, -1, 1)) needs to
    succeed on goal ``name``, or None within :data:`SCRIPTED_LIMIT`."""
    env.reset(options={"task": name})
    for t in range(1, SCRIPTED_LIMIT + 1):
        move = np.clip((env.goal - env.inner.tcp_center) / env.move_unit, -1.0, 1.0)
        if env.step(env.inner.data.mocap_pos[0] + move * env.move_unit)[2]:
            return t
    return None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="reach-v3")
    parser.add_argument("--mt1-seed", type=int, default=0)
    args = parser.parse_args(argv)
    probe = MetaWorldReachEnv(task=args.task, mt1_seed=args.mt1_seed)
    n = len(probe.train_tasks)
    env = MetaWorldReachEnv(
        goals={str(k): k for k in range(n)}, task=args.task, mt1_seed=args.mt1_seed
    )
    goals = goal_positions(env.inner, env.train_tasks)
    env.reset(options={"task": "0"})
    tcp0, mocap0 = env.inner.tcp_center.copy(), env.inner.data.mocap_pos[0].copy()
    # the untrained actor's output 0.5 is the centre of the equilibrium-point box (D80)
    untrained = (env.action_space.low + env.action_space.high) / 2 - (mocap0 - tcp0)
    steps = {k: scripted_steps(env, str(k)) for k in range(n)}
    admissible = [k for k, s in steps.items() if s is not None]
    chosen = derive_reach_goals(goals, untrained, admissible)
    print(
        f"MT1({args.task!r}, seed={args.mt1_seed}): {n} goals, {len(admissible)} admissible; "
        f"tcp start {np.round(tcp0, 3).tolist()}, untrained skill {np.round(untrained, 3).tolist()}"
    )
    a, b = goals[chosen["A"]], goals[chosen["B"]]
    for name, k in chosen.items():
        g = goals[k]
        print(
            f"  {name} = goal {k:2d} {np.round(g, 3).tolist()}  |g-A| {np.linalg.norm(g - a):.3f}"
            f"  |g-B| {np.linalg.norm(g - b):.3f}  |g-untrained| "
            f"{np.linalg.norm(g - untrained):.3f}  scripted steps {steps[k]}  (rho = {REACH_RADIUS})"
        )
    order = tuple(chosen.values())
    print(f"metaworld.goals = {list(order)}")
    if args.task == "reach-v3" and args.mt1_seed == 0 and order != METAWORLD_GOALS:
        print(f"differs from the committed terl.config.METAWORLD_GOALS = {list(METAWORLD_GOALS)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
