"""The planar tasks' transfer geometry: postures in action units and the six-task targets
of decision D74, derived from the paper's transfer structure (Secs. 3.2-3.3).

A target's *posture* is the action in [0, 1]^2 whose desired joint angles (positive
elbow) put the hand on the target's centre; an expert's skill is close to one such
posture.  The *untrained posture* u0 = (0.5, 0.5) is the output of an untrained expert
(small weights, logistic output), where EXP starts every task.  Distances between
postures are Euclidean in action units.

Also D82's rule for six Meta-World reaching goals in two clusters
(:func:`derive_reach_goals`), on the goals' positions in metres."""

from __future__ import annotations

import math

import numpy as np

from ..config import FOUR_TARGETS, ArmConfig
from ..kinematics import forward_kinematics, inverse_kinematics

#: the output of an untrained expert, in action units
UNTRAINED_POSTURE = (0.5, 0.5)
#: D74: the two later tasks of a cluster, at +60 and -60 degrees from u0 -> source
LATER_TASK_ANGLE = math.pi / 3
#: D74: the clusters in the paper's order: source, then its later tasks (+60, -60 degrees)
CLUSTERS = {"A": ("C", "E"), "B": ("D", "F")}
#: D74: the sources are the postures of the *different* test (A then D)
SOURCES = {"A": FOUR_TARGETS["A"], "B": FOUR_TARGETS["D"]}
#: D74's check: d(T, u0) >= this x d(T, S), the similar test's ratio rounded down
MIN_UNTRAINED_RATIO = 3.5


def _ranges(arm: ArmConfig):
    (s_lo, s_hi), (e_lo, e_hi) = arm.shoulder_range_deg, arm.elbow_range_deg
    return (math.radians(s_lo), math.radians(s_hi)), (math.radians(e_lo), math.radians(e_hi))


def posture(xy, arm: ArmConfig = ArmConfig()) -> tuple[float, float]:
    """The action in [0, 1]^2 whose desired posture puts the hand on ``xy`` (may lie
    outside the box for a target outside the joint ranges)."""
    angles = inverse_kinematics(arm.L_s, arm.L_e, *xy)
    if angles is None:
        raise ValueError(f"target {list(xy)} is out of the arm's reach")
    (s_lo, s_hi), (e_lo, e_hi) = _ranges(arm)
    return ((angles[0] - s_lo) / (s_hi - s_lo), (angles[1] - e_lo) / (e_hi - e_lo))


def hand(action, arm: ArmConfig = ArmConfig()) -> tuple[float, float]:
    """The hand position [m] at the desired posture of ``action`` (forward kinematics)."""
    (s_lo, s_hi), (e_lo, e_hi) = _ranges(arm)
    s = s_lo + action[0] * (s_hi - s_lo)
    e = e_lo + action[1] * (e_hi - e_lo)
    return forward_kinematics(arm.L_s, arm.L_e, s, e)


def distance(a, b) -> float:
    return math.dist(a, b)


def similar_step(arm: ArmConfig = ArmConfig()) -> float:
    """delta: the posture distance of the *similar* test's C and D (Sec. 3.2)."""
    return distance(posture(FOUR_TARGETS["C"], arm), posture(FOUR_TARGETS["D"], arm))


def derive_six_targets(arm: ArmConfig = ArmConfig()) -> dict[str, tuple[float, float]]:
    """D74's six targets A..F [m], rounded to 1 mm."""
    delta = similar_step(arm)
    postures = {}
    for source, later in CLUSTERS.items():
        p = posture(SOURCES[source], arm)
        postures[source] = p
        outward = math.atan2(p[1] - UNTRAINED_POSTURE[1], p[0] - UNTRAINED_POSTURE[0])
        for name, sign in zip(later, (1, -1)):
            angle = outward + sign * LATER_TASK_ANGLE
            postures[name] = (p[0] + delta * math.cos(angle), p[1] + delta * math.sin(angle))
    return {name: tuple(round(v, 3) for v in hand(postures[name], arm)) for name in "ABCDEF"}


def source_of(task: str) -> str | None:
    return next((s for s, later in CLUSTERS.items() if task in later), None)


def geometry_rows(targets: dict, order, arm: ArmConfig = ArmConfig()) -> list[dict]:
    """Per later task of ``order``: its posture's distance from its source, from u0 and from
    its nearest earlier task (the quantities D74 checks)."""
    postures = {k: posture(v, arm) for k, v in targets.items()}
    rows = []
    for i, task in enumerate(order):
        source = source_of(task)
        if source is None:
            continue
        earlier = {t: distance(postures[task], postures[t]) for t in order[:i]}
        rows.append(
            {
                "task": task,
                "source": source,
                "to_source": earlier[source],
                "to_untrained": distance(postures[task], UNTRAINED_POSTURE),
                "nearest_earlier": min(earlier, key=earlier.get),
            }
        )
    return rows


def check_six_targets(
    targets: dict, order=tuple("ABCDEF"), arm: ArmConfig = ArmConfig()
) -> list[str]:
    """D74's checks; the list of those that fail (empty when the targets pass)."""
    failures = []
    postures = {k: posture(v, arm) for k, v in targets.items()}
    for name, p in postures.items():
        if not all(0.0 <= x <= 1.0 for x in p):
            failures.append(f"{name}'s posture {p} is outside the action box")
    names = list(targets)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if distance(targets[a], targets[b]) < 2 * arm.reach_radius:
                failures.append(f"the reach discs of {a} and {b} overlap")
    for row in geometry_rows(targets, order, arm):
        if row["to_untrained"] < MIN_UNTRAINED_RATIO * row["to_source"]:
            failures.append(
                f"{row['task']} is {row['to_untrained']:.3f} from u0, less than "
                f"{MIN_UNTRAINED_RATIO} x {row['to_source']:.3f} from "
                f"{row['source']}"
            )
        if row["nearest_earlier"] != row["source"]:
            failures.append(
                f"{row['task']}'s nearest earlier posture is "
                f"{row['nearest_earlier']}, not its source {row['source']}"
            )
    return failures


#: D82: Meta-World's success radius rho [m] (the tcp within it of the goal)
REACH_RADIUS = 0.05
#: D82: a later goal lies in (1, 2] rho of its source, preferring 1.5 rho
LATER_GOAL_RING = (1.0, 2.0, 1.5)
#: D82: a later goal is at least this many rho from the other cluster's source
OTHER_SOURCE_RHO = 4.0


def derive_reach_goals(goals, untrained, admissible, rho: float = REACH_RADIUS) -> dict:
    """D82's six goals {A..F: index into ``goals``} from the goal positions ``goals`` (n, 3),
    the untrained skill's end ``untrained`` (3,) and the ``admissible`` indices (goals a
    scripted controller reaches); uses the geometry alone, no learner's results.

    A, B: the admissible pair farthest apart (the *different* pair, A the lower index).  For
    source S (then the other source S'), later goals g with rho < |g - S| <= 2 rho (S's skill
    misses g, by at most one more radius), |g - S| < |g - untrained| (nearer the source skill
    than the untrained one) and |g - S'| >= 4 rho (no opportunity across clusters); the two
    nearest 1.5 rho from S that are more than rho apart: C, E for A and D, F for B."""
    goals, untrained = np.asarray(goals, float), np.asarray(untrained, float)
    admissible = sorted(int(i) for i in admissible)
    d = np.linalg.norm(goals[:, None] - goals[None], axis=2)
    sub = d[np.ix_(admissible, admissible)]
    i, j = np.unravel_index(sub.argmax(), sub.shape)
    a, b = sorted((admissible[i], admissible[j]))
    chosen = {"A": a, "B": b}
    low, high, prefer = (rho * x for x in LATER_GOAL_RING)
    for source, other, names in ((a, b, ("C", "E")), (b, a, ("D", "F"))):
        candidates = [
            g
            for g in admissible
            if low < d[g, source] <= high
            and d[g, source] < np.linalg.norm(goals[g] - untrained)
            and d[g, other] >= OTHER_SOURCE_RHO * rho
        ]
        candidates.sort(key=lambda g: (abs(d[g, source] - prefer), g))
        picked = []
        for g in candidates:
            if len(picked) < 2 and all(d[g, p] > rho for p in picked):
                picked.append(g)
        if len(picked) < 2:
            raise ValueError(
                f"D82's rule finds only {picked} as later goals of source {source} "
                f"(candidates {candidates}): these goals have no two-cluster structure"
            )
        chosen.update(zip(names, picked))
    return {name: chosen[name] for name in "ABCDEF"}
