"""Measurements of an iCub scene (issue 9's scene properties 1, 2 and 4): geometry of the
touch postures and of the paths to them, the dynamics of a PD move and the arm's movement
time (D72); shared by
``tools/icub_scene_search.py`` (the scene search, D63), the report of an iCub run
and the tests.  Everything is in the robot root frame [m] and in degrees for postures."""

from __future__ import annotations

import copy
from functools import lru_cache

import numpy as np

from ..config import Config
from ..envs.icub import HAND_SITE, SPHERES, ICubScene, posture_searches
from .movement import settle_steps


def action_of(scene, posture_deg):
    return (np.radians(posture_deg) - scene.low) / (scene.high - scene.low)


def hand_path(scene, action, steps: int, stop_on_touch: bool = False):
    """(first sphere touched or None, hand path (n, 3)) of ``steps`` control steps of the
    constant ``action`` from the scene's start posture; with ``stop_on_touch`` the path
    ends at the first touch."""
    scene.reset()
    path, first = [scene.hand()], None
    for _ in range(steps):
        _, _, touched = scene.step(action)
        path.append(scene.hand())
        if touched is not None and first is None:
            first = touched
            if stop_on_touch:
                break
    return first, np.array(path)


def pd_move(scene, posture_deg, steps: int = 400, stop_on_touch: bool = True):
    """(first sphere touched or None, hand path (n, 3)) of the PD move to ``posture_deg``;
    the path ends at the first touch, or (``stop_on_touch=False``) runs all ``steps``, so
    that it does not depend on where the scene's spheres are."""
    return hand_path(scene, action_of(scene, posture_deg), steps, stop_on_touch)


def segment_gaps(scene, q0, q1, n: int = 24):
    """Palm gaps (n, 3) to A, B, C along the straight joint-space segment q0 -> q1 [rad]."""
    import mujoco

    model, data = scene.model, scene.data
    site = model.site(HAND_SITE).id
    reach = scene.icub.sphere_radius + scene.icub.palm_radius
    gaps = np.empty((n, 3))
    for i, s in enumerate(np.linspace(0.0, 1.0, n)):
        data.qpos[scene.qadr] = q0 + s * (q1 - q0)
        mujoco.mj_kinematics(model, data)
        gaps[i] = np.linalg.norm(scene.centres - data.site_xpos[site], axis=1) - reach
    return gaps


def detour_clearance(scene, q_target, target: int, other: int, grid: int = 6):
    """Shortest A-free two-segment path start -> waypoint -> q_target [rad]: (length [deg],
    its least gap to the other target [m]); (inf, nan) if none avoids A and the other."""
    q_start = scene.plant.start
    axes = [np.linspace(lo, hi, grid) for lo, hi in zip(scene.low, scene.high)]
    best = (np.inf, np.nan)
    for w in np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 4):
        length = np.degrees(np.linalg.norm(w - q_start) + np.linalg.norm(q_target - w))
        if length >= best[0]:
            continue
        gaps = np.vstack([segment_gaps(scene, q_start, w), segment_gaps(scene, w, q_target)])
        hit = np.flatnonzero((gaps <= 0).any(axis=1))
        end = hit[0] if len(hit) else len(gaps) - 1
        if len(hit) and gaps[end, target] > 0:  # touched A or the other before the target
            continue
        if not len(hit) and gaps[-1, target] > 0:
            continue
        best = (length, float(gaps[: end + 1, other].min()))
    return best


def touch_posture(scene, point, anchor_deg, starts: int = 48):
    """The posture [deg] within the action ranges that touches ``point`` (hand frame within
    half a touch distance of the closest approach) and lies nearest ``anchor_deg`` in joint
    space (the arm is redundant): of the :func:`terl.envs.icub.posture_searches` from
    ``starts`` grid points, the solution nearest the anchor."""
    reach = scene.icub.sphere_radius + scene.icub.palm_radius
    results = posture_searches(scene, point, starts)
    best = min(r.fun for r in results)
    found = [r.x for r in results if r.fun <= min(best + 0.5 * reach, reach)]
    anchor = np.radians(anchor_deg)
    return np.degrees(min(found, key=lambda q: np.linalg.norm(q - anchor)))


def scene_geometry(config: Config) -> dict:
    """Properties 1-2 of the scene of ``config``: the touch postures of B and C nearest the
    start posture, the first sphere each straight PD move to them touches, |B - C|, the
    joint distance from B's touch posture to the nearest touch posture of C, and the least
    clearance of the shortest A-free path to each target from the other target.  Measured
    once per process and scene (~4 s here: every report of an iCub run shows it), a copy
    returned."""
    return copy.deepcopy(_scene_geometry(config.icub))


@lru_cache(maxsize=8)
def _scene_geometry(icub) -> dict:
    scene = ICubScene(icub)
    centre = {name: np.array(getattr(icub, f"sphere_{name}")) for name in SPHERES}
    start = np.array(icub.start_posture_deg)
    posture = {k: touch_posture(scene, centre[k], start) for k in ("B", "C")}
    nearest_c = touch_posture(scene, centre["C"], posture["B"])
    detour = {
        k: detour_clearance(scene, np.radians(posture[k]), SPHERES.index(k), SPHERES.index(o))
        for k, o in (("B", "C"), ("C", "B"))
    }
    return {
        "posture_B": posture["B"].round(1).tolist(),
        "posture_C": posture["C"].round(1).tolist(),
        "direct_B": pd_move(scene, posture["B"])[0],
        "direct_C": pd_move(scene, posture["C"])[0],
        "bc_distance_m": float(np.linalg.norm(centre["B"] - centre["C"])),
        "touch_both_possible": bool(
            np.linalg.norm(centre["B"] - centre["C"]) <= 2 * (icub.sphere_radius + icub.palm_radius)
        ),
        "joint_distance_deg": float(np.linalg.norm(posture["B"] - nearest_c)),
        "detour_B_clearance_m": detour["B"][1],
        "detour_C_clearance_m": detour["C"][1],
    }


def move_dynamics(config: Config, steps: int = 300) -> dict:
    """Property 4: the move from the start posture to the centre of the action box: peak
    hand speed [m/s] and the time [s] after which the hand stays within 1 cm of its end."""
    _, path = hand_path(ICubScene(config.icub), np.full(4, 0.5), steps)
    dt = config.icub.timestep * config.icub.substeps
    speed = np.linalg.norm(np.diff(path, axis=0), axis=1) / dt
    return {
        "peak_hand_speed_m_s": float(speed.max()),
        "settle_1cm_s": float(settle_steps(path) * dt),
    }


def icub_movement_steps(config: Config, moves: int = 200, seed: int = 0) -> float:
    """Median movement time [steps] of the iCub arm of ``config`` from its start posture
    (``icub.timeout`` steps per move)."""
    return _icub_movement_steps(config.icub, moves, seed)


@lru_cache(maxsize=8)
def _icub_movement_steps(icub, moves: int, seed: int) -> float:
    scene = ICubScene(icub)
    rng = np.random.default_rng(seed)
    times = [settle_steps(hand_path(scene, rng.random(4), icub.timeout)[1]) for _ in range(moves)]
    return float(np.median(times))
