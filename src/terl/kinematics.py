"""Forward and inverse kinematics of the planar two-link arm (Sec. 3.2), on the link
lengths alone: shared by the config's reachability check, the planar arm
(:mod:`terl.envs.planar_arm`) and the transfer geometry
(:mod:`terl.analysis.transfer_geometry`), so that the config needs no environment."""

from __future__ import annotations

import math

from ._jit import jit


@jit(inline=True)
def forward_kinematics(L_s, L_e, theta_s, theta_e):
    """The hand (x forward, y left) in the shoulder frame [m] at joint angles [rad]."""
    x = L_s * math.cos(theta_s) + L_e * math.cos(theta_s + theta_e)
    y = L_s * math.sin(theta_s) + L_e * math.sin(theta_s + theta_e)
    return x, y


def inverse_kinematics(L_s: float, L_e: float, x: float, y: float):
    """Joint angles (rad) with positive elbow that put the hand at (x, y), or None."""
    cos_e = (x * x + y * y - L_s * L_s - L_e * L_e) / (2.0 * L_s * L_e)
    if abs(cos_e) > 1.0:
        return None
    theta_e = math.acos(cos_e)
    theta_s = math.atan2(y, x) - math.atan2(L_e * math.sin(theta_e), L_s + L_e * math.cos(theta_e))
    return theta_s, theta_e
