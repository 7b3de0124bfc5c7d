"""Planar 2-DoF dynamic arm of the TERL paper (Sec. 3.2, eqs. 24-25; docs/spec.md §1).

Pure functions over explicit scalar state ``(theta_s, theta_e, dtheta_s,
dtheta_e)`` (radians, radians/second) and an :class:`ArmParams` record of the
physical constants.  The Gymnasium environment and the compiled experiment loop
both call these functions; there is no second copy of the dynamics.

Symbols follow eq. 24: ``M`` mass [kg], ``L`` link length [m], ``S`` distance
from the joint to the link's centre of mass [m], ``I`` rotational inertia
[kg m^2], ``B`` viscosity [N m s/rad]; subscript ``s`` shoulder, ``e`` elbow.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .._jit import jit
from ..kinematics import forward_kinematics


class ArmParams(NamedTuple):
    """Physical and control constants of the planar arm (all SI, angles in rad)."""

    L_s: float  #: upper-arm length [m]
    L_e: float  #: forearm length [m]
    S_e: float  #: elbow joint to forearm centre of mass [m]
    M_e: float  #: forearm mass [kg]
    I_s: float  #: upper-arm rotational inertia [kg m^2]
    I_e: float  #: forearm rotational inertia [kg m^2]
    B_s: float  #: shoulder viscosity [N m s/rad]
    B_e: float  #: elbow viscosity [N m s/rad]
    K_p: float  #: PD proportional gain, eq. 25 [N m/rad]
    K_d: float  #: PD derivative gain, eq. 25 [N m s/rad]
    dt: float  #: integration and control step [s]
    shoulder_min: float  #: shoulder lower limit [rad]
    shoulder_max: float  #: shoulder upper limit [rad]
    elbow_min: float  #: elbow lower limit [rad]
    elbow_max: float  #: elbow upper limit [rad]
    enforce_limits: bool  #: clamp at the joint limits (off only for physics tests)


def arm_params(config, enforce_limits: bool = True) -> ArmParams:
    """The :class:`ArmParams` of a :class:`terl.config.Config`'s ``arm`` section."""
    a = config.arm
    return ArmParams(
        L_s=a.L_s,
        L_e=a.L_e,
        S_e=a.S_e,
        M_e=a.M_e,
        I_s=a.I_s,
        I_e=a.I_e,
        B_s=a.B_s,
        B_e=a.B_e,
        K_p=a.K_p,
        K_d=a.K_d,
        dt=a.dt,
        shoulder_min=math.radians(a.shoulder_range_deg[0]),
        shoulder_max=math.radians(a.shoulder_range_deg[1]),
        elbow_min=math.radians(a.elbow_range_deg[0]),
        elbow_max=math.radians(a.elbow_range_deg[1]),
        enforce_limits=enforce_limits,
    )


@jit
def pd_torque(K_p, K_d, theta, dtheta, theta_des):
    """Eq. 25: q = K_p (theta_des - theta) - K_d dtheta, for one joint [N m]."""
    return K_p * (theta_des - theta) - K_d * dtheta


@jit
def inertia_matrix(arm, theta_e):
    """Eq. 24's inertia matrix H(theta) = [[H_ss, H_se], [H_se, H_ee]] [kg m^2]."""
    h = arm.M_e * arm.L_s * arm.S_e
    cos_e = math.cos(theta_e)
    H_ss = arm.I_s + arm.I_e + 2.0 * h * cos_e + arm.M_e * arm.L_s * arm.L_s
    H_se = arm.I_e + h * cos_e
    return H_ss, H_se, arm.I_e


@jit
def joint_accelerations(arm, theta_e, dtheta_s, dtheta_e, q_s, q_e):
    """Eq. 24 solved for the joint accelerations (ddtheta_s, ddtheta_e) [rad/s^2].

    Eq. 24 reads q = H(theta) ddtheta + c(theta, dtheta) + B dtheta; the 2x2
    system is solved in closed form.
    """
    H_ss, H_se, H_ee = inertia_matrix(arm, theta_e)
    h = arm.M_e * arm.L_s * arm.S_e
    sin_e = math.sin(theta_e)
    rhs_s = q_s + h * (2.0 * dtheta_s + dtheta_e) * dtheta_e * sin_e - arm.B_s * dtheta_s
    rhs_e = q_e - h * dtheta_s * dtheta_s * sin_e - arm.B_e * dtheta_e
    det = H_ss * H_ee - H_se * H_se
    dd_s = (H_ee * rhs_s - H_se * rhs_e) / det
    dd_e = (H_ss * rhs_e - H_se * rhs_s) / det
    return dd_s, dd_e


@jit
def state_derivative(arm, theta_s, theta_e, dtheta_s, dtheta_e, des_s, des_e):
    """Time derivative of the arm state under PD control toward (des_s, des_e)."""
    q_s = pd_torque(arm.K_p, arm.K_d, theta_s, dtheta_s, des_s)
    q_e = pd_torque(arm.K_p, arm.K_d, theta_e, dtheta_e, des_e)
    dd_s, dd_e = joint_accelerations(arm, theta_e, dtheta_s, dtheta_e, q_s, q_e)
    return dtheta_s, dtheta_e, dd_s, dd_e


@jit
def rk4_step(arm, theta_s, theta_e, dtheta_s, dtheta_e, des_s, des_e, dt):
    """One classical 4th-order Runge-Kutta step of length ``dt``.

    The PD torque (eq. 25) is re-evaluated inside every sub-stage (docs/spec.md §1).
    """
    k1 = state_derivative(arm, theta_s, theta_e, dtheta_s, dtheta_e, des_s, des_e)
    k2 = state_derivative(
        arm,
        theta_s + 0.5 * dt * k1[0],
        theta_e + 0.5 * dt * k1[1],
        dtheta_s + 0.5 * dt * k1[2],
        dtheta_e + 0.5 * dt * k1[3],
        des_s,
        des_e,
    )
    k3 = state_derivative(
        arm,
        theta_s + 0.5 * dt * k2[0],
        theta_e + 0.5 * dt * k2[1],
        dtheta_s + 0.5 * dt * k2[2],
        dtheta_e + 0.5 * dt * k2[3],
        des_s,
        des_e,
    )
    k4 = state_derivative(
        arm,
        theta_s + dt * k3[0],
        theta_e + dt * k3[1],
        dtheta_s + dt * k3[2],
        dtheta_e + dt * k3[3],
        des_s,
        des_e,
    )
    w = dt / 6.0
    return (
        theta_s + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        theta_e + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        dtheta_s + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        dtheta_e + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
    )


@jit
def clamp_joint(theta, dtheta, low, high):
    """A joint past a limit is clamped there and its outward velocity set to 0."""
    if theta < low:
        return low, max(dtheta, 0.0)
    if theta > high:
        return high, min(dtheta, 0.0)
    return theta, dtheta


@jit
def desired_posture(arm, action_s, action_e):
    """Map an action in [0, 1]^2 (clipped) linearly onto the joint ranges [rad]."""
    a_s = min(max(action_s, 0.0), 1.0)
    a_e = min(max(action_e, 0.0), 1.0)
    return (
        arm.shoulder_min + a_s * (arm.shoulder_max - arm.shoulder_min),
        arm.elbow_min + a_e * (arm.elbow_max - arm.elbow_min),
    )


@jit
def arm_step(arm, theta_s, theta_e, dtheta_s, dtheta_e, action_s, action_e):
    """One control step: action -> desired posture -> RK4 over ``arm.dt`` -> limits."""
    des_s, des_e = desired_posture(arm, action_s, action_e)
    theta_s, theta_e, dtheta_s, dtheta_e = rk4_step(
        arm, theta_s, theta_e, dtheta_s, dtheta_e, des_s, des_e, arm.dt
    )
    if arm.enforce_limits:
        theta_s, dtheta_s = clamp_joint(theta_s, dtheta_s, arm.shoulder_min, arm.shoulder_max)
        theta_e, dtheta_e = clamp_joint(theta_e, dtheta_e, arm.elbow_min, arm.elbow_max)
    return theta_s, theta_e, dtheta_s, dtheta_e


@jit
def hand_position(arm, theta_s, theta_e):
    """Forward kinematics: hand (x forward, y left) in the shoulder frame [m]."""
    return forward_kinematics(arm.L_s, arm.L_e, theta_s, theta_e)


@jit
def target_reached(arm, theta_s, theta_e, target_x, target_y, radius):
    """True when the hand is within ``radius`` of the target centre (docs/spec.md §1)."""
    x, y = hand_position(arm, theta_s, theta_e)
    return (x - target_x) ** 2 + (y - target_y) ** 2 <= radius * radius


@jit
def reach_reward(reached):
    """The planar task's reward (Sec. 3.2): 1 on the step the target is reached, else 0;
    reaching ends the trial."""
    return 1.0 if reached else 0.0


@jit
def sample_start_posture(arm, rng, target_x, target_y, radius):
    """Uniform posture over the joint box, resampled while the hand is on the target."""
    while True:
        theta_s = arm.shoulder_min + rng.random() * (arm.shoulder_max - arm.shoulder_min)
        theta_e = arm.elbow_min + rng.random() * (arm.elbow_max - arm.elbow_min)
        if not target_reached(arm, theta_s, theta_e, target_x, target_y, radius):
            return theta_s, theta_e


@jit
def mechanical_energy(arm, theta_e, dtheta_s, dtheta_e):
    """Kinetic energy 1/2 dtheta^T H dtheta [J]: the planar arm has no potential."""
    H_ss, H_se, H_ee = inertia_matrix(arm, theta_e)
    return 0.5 * (
        H_ss * dtheta_s * dtheta_s + 2.0 * H_se * dtheta_s * dtheta_e + H_ee * dtheta_e * dtheta_e
    )
