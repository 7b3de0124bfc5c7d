"""Find the iCub scene (spheres A, B, C) by the rule of docs/decisions.md D63: score candidate
sphere positions on the scene properties 1-4 of issue 9, with geometry, PD moves and short
EXP runs on the search seeds (100-102, never the evaluation seeds 0-19).

    python tools/icub_scene_search.py --out runs/scene-search --candidates 24 \
        --constructed 16 --near-target 16 --behind --beside       # the search as run
    python tools/icub_scene_search.py --out runs/scene-search --transfer   # D76
    python tools/icub_scene_search.py --out runs/scene-d95 --transfer --same-difficulty  # D95

Candidates, in rounds (every row is kept in ``OUT/candidates.json``; rerunning resumes, and
scores the learning rules again where the agent or terl's source changed):
round 1, the issue's starting point and ``--candidates`` perturbations of it (each sphere
centre moved by up to ``--spread`` per axis, a fixed generator); round 2
(``--constructed``), B and C at the hand positions of interior postures 25 deg apart, A on
the PD path to B at 40-70% of its length; round 3 (``--near-target``), the same with A at
70-90%; round 4 (``--near-trained``, dropped: see D63), C near the posture at which
a trained EXP touches B; round 5 (``--behind``), C = B rotated about the axis from the start
hand position through A; round 6 (``--beside``), C beside the hand path of a trained EXP to
B; round 7 (``--transfer``, D76, by its own rule in ``transfer_search``), C beside
B's trained route of the D63 scene, closest first; round 8 (``--transfer
--same-difficulty``, D95), round 7 with C no harder nor easier than B for EXP.  All with
the ``[icub]`` defaults otherwise (gains, touch model, timeout) and the
``icub`` protocol's agent.  The rule, fixed before the candidates ran (two changes on the
way are recorded in D63):

1. geometry (every candidate): all spheres reachable; |B - C| > 2 (sphere + palm radius)
   + ``BC_MARGIN``, so no posture touches both; the PD move from the start posture to the
   posture touching B (C) nearest the start posture touches A first; the shortest A-free
   two-segment joint-space path (start -> waypoint -> touch posture, waypoints on a 6^4
   grid of the action box) to each target keeps >= 2 cm from the other target's touch
   zone;
2. learning screen (geometric passes): EXP's mean reward over its first 100 trials of B
   and of C is negative, with more than twice as many trials ending on A as on the target
   (search seeds, ``--screen-trials``);
3. among the survivors, the smallest joint-space distance between the touch posture of B
   and the touch posture of C nearest it (the most similar sensorimotor mapping);
4. confirmed on the chosen one: EXP's 100-trial mean reward on B first exceeds 0.8 after
   >= 800 trials and within ``--confirm-trials``, and on C within ``--confirm-trials``, on
   every search seed (else the next in order of 3).

The table and the choice are printed.  Property 4 (peak hand speed, settling time of a move
to the action box centre) is measured for the gains in use and printed with the choice.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

START = {"A": (-0.390, 0.167, 0.239), "B": (-0.362, 0.102, 0.196), "C": (-0.417, 0.070, 0.259)}
SEARCH_SEEDS = (100, 101, 102)
#: round 1's chosen candidate (its B passed, its C at the J0 limit was never learned)
ROUND1_BEST = 17


def candidates(n: int, spread: float, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = [dict(START)]
    for _ in range(n):
        out.append(
            {
                k: tuple(np.round(np.add(v, rng.uniform(-spread, spread, 3)), 3).tolist())
                for k, v in START.items()
            }
        )
    return out


def constructed(
    n: int, seed: int = 1, separation_deg: float = 25.0, along=(0.4, 0.7)
) -> list[dict]:
    """Round 2 (D63): B at the hand position of a posture q_B drawn from the middle
    half of the action box, C at that of q_B + ``separation_deg`` in a random direction
    (kept within the middle 70%), A on the hand path of the PD move from the start posture
    to q_B, at a random 40-70% of its length; kept if A is more than a touch diameter + 1 cm
    from B and C."""
    from terl import Config
    from terl.analysis.icub_scene import pd_move
    from terl.envs.icub import ICubScene, scene_reset

    icub = Config().icub
    scene = ICubScene(icub)
    low, high = scene.low, scene.high
    reach = icub.sphere_radius + icub.palm_radius
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q_b = low + rng.uniform(0.25, 0.75, 4) * (high - low)
        step = rng.normal(size=4)
        q_c = np.clip(
            q_b + np.radians(separation_deg) * step / np.linalg.norm(step),
            low + 0.15 * (high - low),
            high - 0.15 * (high - low),
        )
        hand = []
        for q in (q_b, q_c):
            scene_reset(scene.api, scene.plant, q, np.zeros(4))
            hand.append(scene.hand())
        b, c = hand
        _, path = pd_move(scene, np.degrees(q_b), stop_on_touch=False)  # whatever the
        # default scene's spheres: the pool depends on the rule's seed alone
        arc = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        a = path[np.searchsorted(arc, rng.uniform(*along) * arc[-1])]
        if min(np.linalg.norm(a - b), np.linalg.norm(a - c)) > 2 * reach + 0.01:
            out.append({k: tuple(np.round(v, 3).tolist()) for k, v in zip("ABC", (a, b, c))})
    return out


def trained_posture(spheres: dict, seed: int = SEARCH_SEEDS[0], trials: int = 2500):
    """The mean posture [deg] at which EXP, trained ``trials`` trials on B of ``spheres``
    (search seed), touches B in 20 frozen trials."""
    from terl.experiments.lane import Lane

    lane = Lane(config_of(spheres, [seed]), "EXP", seed)
    lane.trials(np.zeros(trials, np.int64), True)
    touches = []
    for _ in range(20):
        if lane.trials(np.zeros(1, np.int64), False)["outcome"][0] == 0:
            touches.append(np.degrees(lane.buf.theta))
    if not touches:
        raise RuntimeError(
            f"EXP trained {trials} trials on B of {spheres} touches B in none of "
            f"20 frozen trials: no posture to place C near"
        )
    return np.mean(touches, axis=0)


def near_trained(n: int, base: dict, seed: int = 3, separation_deg: float = 20.0) -> list[dict]:
    """Round 4 (D63): A and B of ``base`` (round 1's best B); C at the hand position
    of a posture ``separation_deg`` from the posture at which a trained EXP touches B, in a
    random direction, within the middle 80% of the action box."""
    from terl import Config
    from terl.envs.icub import ICubScene, scene_reset

    scene = ICubScene(Config().icub)
    low, high = scene.low, scene.high
    q_b = np.radians(trained_posture(base))
    reach = scene.icub.sphere_radius + scene.icub.palm_radius
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        step = rng.normal(size=4)
        q_c = np.clip(
            q_b + np.radians(separation_deg) * step / np.linalg.norm(step),
            low + 0.1 * (high - low),
            high - 0.1 * (high - low),
        )
        scene_reset(scene.api, scene.plant, q_c, np.zeros(4))
        c = scene.hand()
        if (
            min(np.linalg.norm(c - np.array(base["A"])), np.linalg.norm(c - np.array(base["B"])))
            > 2 * reach + 0.01
        ):
            out.append({"A": base["A"], "B": base["B"], "C": tuple(np.round(c, 3).tolist())})
    return out


def behind_obstacle(
    base: dict,
    angles_deg=(45, -45, 60, -60, 90, -90, 120, -120, 150, -150, 180),
    scale: float = 1.0,
) -> list[dict]:
    """Round 5 (D63): A and B of ``base``; C = A + ``scale`` R (B - A), R the
    rotation by each angle about the axis from the start hand position through A, so that C
    lies behind A as seen from the start, as B does, at (``scale`` x) B's distance from A."""
    from terl import Config
    from terl.envs.icub import ICubScene

    scene = ICubScene(Config().icub)
    scene.reset()
    a, b = np.array(base["A"]), np.array(base["B"])
    axis = (a - scene.hand()) / np.linalg.norm(a - scene.hand())
    out = []
    for angle in np.radians(angles_deg):
        v = b - a  # Rodrigues' rotation of v about axis
        c = a + scale * (
            v * np.cos(angle)
            + np.cross(axis, v) * np.sin(angle)
            + axis * np.dot(axis, v) * (1 - np.cos(angle))
        )
        out.append({"A": base["A"], "B": base["B"], "C": tuple(np.round(c, 3).tolist())})
    return out


def trained_path(spheres: dict, seed: int = SEARCH_SEEDS[0], trials: int = 2000):
    """The hand path (n, 3) of a frozen trial in which EXP, trained ``trials`` trials on B
    of ``spheres`` (search seed), touches B."""
    from terl.experiments.lane import Lane

    lane = Lane(config_of(spheres, [seed]), "EXP", seed)
    lane.trials(np.zeros(trials, np.int64), True)
    for _ in range(20):
        hand = np.full((801, 3), np.nan)
        out = lane.trials(np.zeros(1, np.int64), False, hand=hand)
        if out["outcome"][0] == 0:
            return hand[: int(out["steps"][0]) + 1]
    raise RuntimeError(
        f"EXP trained {trials} trials on B of {spheres} touches B in none of 20 frozen trials"
    )


def beside_path(
    base: dict, fractions=(0.5, 0.6, 0.7, 0.8), clearance: float = 0.02, turns=(0, 90, 180, 270)
) -> list[dict]:
    """Round 6 (D63): A and B of ``base``; C beside the hand path by which a trained
    EXP reaches B: at each ``fraction`` of its length, offset perpendicular to the path
    (each of ``turns`` about it) so that C's touch zone keeps ``clearance`` from the path.
    A learner that reuses B's movement then passes C closely; B is not on the way to C."""
    from terl import Config

    icub = Config().icub
    reach = icub.sphere_radius + icub.palm_radius
    path = trained_path(base)
    arc = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    out = []
    for fraction in fractions:
        i = int(np.searchsorted(arc, fraction * arc[-1]))
        tangent = path[min(i + 1, len(path) - 1)] - path[max(i - 1, 0)]
        tangent /= np.linalg.norm(tangent)
        normal = np.cross(tangent, [0.0, 0.0, 1.0])
        normal /= np.linalg.norm(normal)
        for turn in np.radians(turns):
            side = normal * np.cos(turn) + np.cross(tangent, normal) * np.sin(turn)
            c = path[i] + (reach + clearance) * side
            out.append({"A": base["A"], "B": base["B"], "C": tuple(np.round(c, 3).tolist())})
    return out


#: D63's scene (its second and third passes' choice, candidate 27): the base of rounds 7 and 8,
#: whose B route their candidates lie beside (the ``[icub]`` defaults moved C since, D76)
D63_SCENE = {"A": (-0.413, 0.191, 0.185), "B": (-0.407, 0.023, 0.148), "C": (-0.419, 0.125, 0.120)}
#: D95 (round 8): EXP's mean solve trial on C over that on B, on the search seeds, within this
#: band ([0.8, 1.25], symmetric in the ratio's logarithm): C no other difficulty than B
DIFFICULTY_BAND = (0.8, 1.25)
#: D76 (round 7): where along B's trained route, and C's touch-zone clearances from it
TRANSFER_FRACTIONS = (0.6, 0.7, 0.8)
TRANSFER_CLEARANCES = (0.005, 0.0075, 0.01, 0.015)
TRANSFER_TURNS = tuple(range(0, 360, 45))


def transfer_candidates(base: dict) -> list[dict]:
    """Round 7 (D76): A and B of ``base``; C beside B's trained route (round 6's
    construction) at every fraction, direction and touch-zone clearance of D76,
    each row tagged with its clearance."""
    out = []
    for clearance in TRANSFER_CLEARANCES:
        for c in beside_path(base, TRANSFER_FRACTIONS, clearance, TRANSFER_TURNS):
            out.append({**c, "clearance": clearance})
    return out


def transfer_geometry(spheres: dict) -> dict:
    """Decision 76's rule 1 inputs: reachability, the touch postures of B and C, the first
    sphere each straight PD move touches, |B - C|, |A - C| and the joint distance from B's
    touch posture to C's nearest one (no detour clearances)."""
    from terl.analysis.icub_scene import pd_move, touch_posture
    from terl.envs.icub import ICubModelError, ICubScene, check_spheres_reachable

    config = config_of(spheres)
    scene = ICubScene(config.icub)
    try:
        check_spheres_reachable(scene)
    except ICubModelError as err:
        return {"reachable": False, "why": str(err)}
    centre = {k: np.array(spheres[k]) for k in "ABC"}
    start = np.array(config.icub.start_posture_deg)
    posture = {k: touch_posture(scene, centre[k], start) for k in ("B", "C")}
    nearest_c = touch_posture(scene, centre["C"], posture["B"])
    return {
        "reachable": True,
        "posture_B": posture["B"].round(1).tolist(),
        "posture_C": posture["C"].round(1).tolist(),
        "direct_B": pd_move(scene, posture["B"])[0],
        "direct_C": pd_move(scene, posture["C"])[0],
        "bc_distance_m": float(np.linalg.norm(centre["B"] - centre["C"])),
        "ac_distance_m": float(np.linalg.norm(centre["A"] - centre["C"])),
        "joint_distance_deg": float(np.linalg.norm(posture["B"] - nearest_c)),
    }


def transfer_geometry_pass(g: dict) -> bool:
    """Decision 76's rule 1 on the stored geometry of a candidate."""
    from terl import Config

    icub = Config().icub
    reach = icub.sphere_radius + icub.palm_radius
    return bool(
        g.get("reachable")
        and g["bc_distance_m"] > 2 * reach
        and g["ac_distance_m"] > 2 * reach
        and g["direct_B"] == "A"
        and g["direct_C"] == "A"
    )


def overrides(spheres: dict) -> list[str]:
    return [f"icub.sphere_{k}={list(v)}" for k, v in spheres.items()]


def config_of(spheres: dict, seeds=(0,), models=("EXP",)):
    from terl import make_config

    return make_config("icub", seeds=list(seeds), models=list(models), overrides=overrides(spheres))


def geometry(spheres: dict) -> dict:
    from terl.analysis.icub_scene import scene_geometry
    from terl.envs.icub import ICubModelError, ICubScene, check_spheres_reachable

    config = config_of(spheres)
    try:
        check_spheres_reachable(ICubScene(config.icub))
    except ICubModelError as err:
        return {"reachable": False, "why": str(err)}
    return {"reachable": True, **scene_geometry(config)}


#: rule 1's margin beyond two touch radii for |B - C| [m]: 1 cm in rounds 1-4; from round 5
#: none, the exact condition for "no posture touches both" with the palm touch (D63)
BC_MARGIN = 0.0


def geometry_pass(g: dict) -> bool:
    """Rule 1 on the stored geometry of a candidate."""
    from terl import Config

    icub = Config().icub
    reach = icub.sphere_radius + icub.palm_radius
    return bool(
        g.get("reachable")
        and g["bc_distance_m"] > 2 * reach + BC_MARGIN
        and g["direct_B"] == "A"
        and g["direct_C"] == "A"
        and min(g["detour_B_clearance_m"], g["detour_C_clearance_m"]) >= 0.02
    )


def first_trials(spheres: dict, trials: int) -> dict:
    """EXP's first ``trials`` trials of B and of C on the search seeds (fresh lanes)."""
    from terl.experiments.lane import Lane

    config = config_of(spheres, SEARCH_SEEDS)
    out = {}
    for k, name in enumerate(("B", "C")):
        reward, on_a, on_target = [], 0, 0
        for seed in SEARCH_SEEDS:
            rec = Lane(config, "EXP", seed).trials(np.full(trials, k), True)
            reward.append(float(rec["reward"].mean()))
            on_a += int((rec["outcome"] == 2).sum())
            on_target += int((rec["outcome"] == 0).sum())
        out[name] = {
            "reward": float(np.mean(reward)),
            "per_seed": reward,
            "on_A": on_a,
            "on_target": on_target,
        }
    out["screen_pass"] = all(
        out[n]["reward"] < 0 and out[n]["on_A"] > 2 * out[n]["on_target"] for n in ("B", "C")
    )
    return out


def exp_learning(spheres: dict, seed: int, task: int, trials: int):
    """EXP's rewards and outcomes over its first ``trials`` trials of ``task`` (a fresh
    lane)."""
    from terl.experiments.lane import Lane

    rec = Lane(config_of(spheres, [seed]), "EXP", seed).trials(np.full(trials, task), True)
    return rec["reward"], rec["outcome"]


def solve_trial(spheres: dict, trials: int) -> dict:
    """The trial at which EXP's 100-trial mean reward first exceeds 0.8, on B and on C
    (search seeds, fresh lanes, one process per core)."""
    import multiprocessing as mp

    from terl.analysis.claims import solved_at
    from terl.experiments.runner import default_workers

    jobs = [(spheres, seed, k, trials) for k in (0, 1) for seed in SEARCH_SEEDS]
    with mp.get_context("spawn").Pool(min(len(jobs), default_workers())) as pool:
        learned = pool.starmap(exp_learning, jobs)
    n = len(SEARCH_SEEDS)
    rewards = [r for r, _ in learned]
    out = {"solved_B": solved_at(rewards[:n]), "solved_C": solved_at(rewards[n:])}
    out["confirm_pass"] = all(s is not None and s >= 800 for s in out["solved_B"]) and all(
        s is not None for s in out["solved_C"]
    )
    # D76: the share of B's last 1000 learning trials that end on C (outcome code)
    from terl.engine.records import OUTCOMES

    last_b = np.concatenate([o[-1000:] for _, o in learned[:n]])
    out["B_ends_on_C"] = float(np.mean(last_b == OUTCOMES.index("other")))
    return out


def scored_with() -> str:
    """What the learning scores (rules 2 and 4) depend on besides the spheres: the icub
    protocol's agent section and terl's source hash; a cached row scored with another is
    scored again (its geometry is kept)."""
    from terl._source import source_hash

    agent = json.dumps(config_of(START).to_dict()["agent"], sort_keys=True)
    return f"{source_hash()[:12]}-{hashlib.sha256(agent.encode()).hexdigest()[:12]}"


def dynamics(spheres: dict) -> dict:
    from terl.analysis.icub_scene import move_dynamics

    return move_dynamics(config_of(spheres))


def difficulty_ratio(confirm: dict) -> float:
    """D95: EXP's mean trial to solve C over its mean on B (search seeds; inf if one is
    unsolved)."""
    b, c = confirm["solved_B"], confirm["solved_C"]
    if None in b or None in c:
        return float("inf")
    return float(np.mean(c) / np.mean(b))


def transfer_pass(confirm: dict, same_difficulty: bool) -> bool:
    """D76's rule 3 on a confirmed row (EXP solves both; B's last 1000 trials end on C at most
    1% of the time), and with ``same_difficulty`` D95's band on :func:`difficulty_ratio`."""
    low, high = DIFFICULTY_BAND
    return bool(
        confirm["confirm_pass"]
        and confirm["B_ends_on_C"] <= 0.01
        and (not same_difficulty or low <= difficulty_ratio(confirm) <= high)
    )


def transfer_search(
    out: Path, screen_trials: int, confirm_trials: int, same_difficulty: bool = False
) -> dict | None:
    """Round 7, D76's rule (round 8 with ``same_difficulty``: D95's rule, D76's with C's
    difficulty for EXP within :data:`DIFFICULTY_BAND` of B's): C beside B's trained route
    of the D63 scene, the smallest clearance first; returns the chosen row (every scored
    row is kept in ``OUT/transfer_candidates.json``; rerunning resumes)."""
    base = D63_SCENE
    path = out / "transfer_candidates.json"
    cached = {
        json.dumps(r["spheres"], sort_keys=True): r
        for r in (json.loads(path.read_text()) if path.exists() else [])
    }
    scorer = scored_with()
    rows = []
    for i, c in enumerate(transfer_candidates(base)):
        spheres = {k: c[k] for k in "ABC"}
        row = cached.get(json.dumps(spheres, sort_keys=True), {"spheres": spheres})
        row.update(candidate=i, clearance=c["clearance"])
        if row.get("scored_with") != scorer:
            for stage in ("screen", "confirm"):
                row.pop(stage, None)
            row["scored_with"] = scorer
        rows.append(row)

    def save():
        path.write_text(json.dumps(rows, indent=1))

    for clearance in TRANSFER_CLEARANCES:
        level = [r for r in rows if r["clearance"] == clearance]
        for row in level:
            if "geometry" not in row:
                row["geometry"] = transfer_geometry(row["spheres"])
                save()
            row["geometry"]["geometry_pass"] = transfer_geometry_pass(row["geometry"])
        passing = sorted(
            (r for r in level if r["geometry"]["geometry_pass"]),
            key=lambda r: (r["geometry"]["joint_distance_deg"], r["candidate"]),
        )
        print(
            f"clearance {100 * clearance:.2f} cm: {len(passing)} of {len(level)} pass rule 1",
            flush=True,
        )
        for row in passing:
            if "screen" not in row:
                row["screen"] = first_trials(row["spheres"], screen_trials)
                save()
            if not row["screen"]["screen_pass"]:
                continue
            if "confirm" not in row:
                row["confirm"] = solve_trial(row["spheres"], confirm_trials)
                save()
            c = row["confirm"]
            print(
                f"  candidate {row['candidate']}: B {c['solved_B']} C {c['solved_C']} "
                f"(C / B {difficulty_ratio(c):.2f}), "
                f"B's last 1000 trials on C {100 * c['B_ends_on_C']:.1f}%",
                flush=True,
            )
            if transfer_pass(c, same_difficulty):
                row["dynamics"] = dynamics(row["spheres"])
                save()
                return row
    return None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--candidates", type=int, default=24)
    parser.add_argument("--spread", type=float, default=0.025)
    parser.add_argument(
        "--constructed",
        type=int,
        default=0,
        help="round 2: this many constructed candidates (after round 1's)",
    )
    parser.add_argument(
        "--near-trained",
        type=int,
        default=0,
        help="round 4: this many candidates with round 1's A and B (candidate "
        "17) and C near EXP's trained touch posture of B",
    )
    parser.add_argument(
        "--beside",
        action="store_true",
        help="round 6: candidates with the starting point's A and B and C "
        "beside the trained path to B",
    )
    parser.add_argument(
        "--behind",
        action="store_true",
        help="round 5: candidates with round 1's A and B and C behind A",
    )
    parser.add_argument(
        "--near-target",
        type=int,
        default=0,
        help="round 3: this many constructed candidates with A at 70-90%% of "
        "the path to B (after round 2's)",
    )
    parser.add_argument(
        "--transfer",
        action="store_true",
        help="round 7 alone (D76): C beside B's trained route of the D63 scene, by its own rule",
    )
    parser.add_argument(
        "--same-difficulty",
        action="store_true",
        help="with --transfer, round 8 (D95): D76's rule, and EXP's solve trial on C "
        "within DIFFICULTY_BAND of its solve trial on B",
    )
    parser.add_argument("--screen-trials", type=int, default=100)
    parser.add_argument("--confirm-trials", type=int, default=5000)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.transfer:
        chosen = transfer_search(
            args.out, args.screen_trials, args.confirm_trials, args.same_difficulty
        )
        print(
            f"no candidate passes {'D95' if args.same_difficulty else 'D76'}'s rule"
            if chosen is None
            else f"chosen: candidate {chosen['candidate']}: {chosen['spheres']}\n"
            + json.dumps(
                {k: chosen[k] for k in ("geometry", "screen", "confirm", "dynamics")}, indent=1
            )
        )
        return
    path = args.out / "candidates.json"
    rows = json.loads(path.read_text()) if path.exists() else []
    cached = {json.dumps(r["spheres"], sort_keys=True): r for r in rows}
    done = {}  # this pool's rows, in its order (cached rows of other pools are not kept)
    scorer = scored_with()

    def save():
        path.write_text(json.dumps(list(done.values()), indent=1))

    pool = (
        candidates(args.candidates, args.spread)
        + constructed(args.constructed)
        + constructed(args.near_target, seed=2, along=(0.7, 0.9))
    )
    if args.near_trained:
        pool += near_trained(args.near_trained, pool[ROUND1_BEST])
    if args.beside:
        pool += beside_path(pool[0])
    if args.behind:  # round 5, then its refinement between the -45 and -60 degree rotations
        pool += behind_obstacle(pool[ROUND1_BEST])
        pool += [
            c
            for scale in (1.0, 1.1, 1.2, 1.3)
            for c in behind_obstacle(pool[ROUND1_BEST], (-48, -52, -56), scale)
        ]
    for i, spheres in enumerate(pool):
        key = json.dumps(spheres, sort_keys=True)
        row = done.setdefault(key, cached.get(key, {"spheres": spheres}))
        row["candidate"] = i
        if row.get("scored_with") != scorer:  # scores of another agent or source: redone
            for stage in ("screen", "confirm", "dynamics"):
                row.pop(stage, None)
            row["scored_with"] = scorer
        if "geometry" not in row:
            row["geometry"] = geometry(spheres)
            save()
        g = row["geometry"]
        g["geometry_pass"] = geometry_pass(g)
        if g["geometry_pass"] and "screen" not in row:
            row["screen"] = first_trials(spheres, args.screen_trials)
            save()
        print(
            f"{i:3d} geometry {'pass' if g.get('geometry_pass') else 'fail'}"
            f" {'' if 'screen' not in row else row['screen']['screen_pass']}",
            flush=True,
        )
    survivors = sorted(
        (r for r in done.values() if r.get("screen", {}).get("screen_pass")),
        key=lambda r: r["geometry"]["joint_distance_deg"],
    )
    chosen = None
    for row in survivors:
        if "confirm" not in row:
            row["confirm"] = solve_trial(row["spheres"], args.confirm_trials)
            save()
        if row["confirm"]["confirm_pass"]:
            chosen = row
            break
    print(
        f"{'#':>3} {'geom':>4} {'|B-C| cm':>8} {'dq deg':>7} {'EXP B':>6} {'EXP C':>6} "
        f"{'confirm':>18}"
    )
    for r in sorted(done.values(), key=lambda r: r["candidate"]):
        g, s, c = r["geometry"], r.get("screen", {}), r.get("confirm", {})
        print(
            f"{r['candidate']:3d} {'ok' if g.get('geometry_pass') else '-':>4} "
            f"{100 * g.get('bc_distance_m', np.nan):8.1f} "
            f"{g.get('joint_distance_deg', np.nan):7.1f} "
            f"{s.get('B', {}).get('reward', np.nan):6.2f} {s.get('C', {}).get('reward', np.nan):6.2f}"
            f" {c.get('solved_B', '')!s:>18} {c.get('solved_C', '')!s:>18}"
        )
    if chosen is None:
        print("no candidate passes the rule")
        return
    chosen["dynamics"] = dynamics(chosen["spheres"])
    save()
    print(f"chosen: candidate {chosen['candidate']}: {chosen['spheres']}")
    print(
        json.dumps({k: chosen[k] for k in ("geometry", "screen", "confirm", "dynamics")}, indent=1)
    )


if __name__ == "__main__":
    main()
