"""Planar arm dynamics (eqs. 24-25): energy, RK4 order, PD control, joint limits."""

import math

import numpy as np
import pytest

from terl import Config
from terl.config import apply_overrides
from terl.envs.planar_arm import arm_params, arm_step, mechanical_energy, rk4_step


def free_arm():
    """Zero torque (K_p = K_d = 0), zero viscosity, no limits."""
    cfg = apply_overrides(Config(), ["arm.K_p=0", "arm.K_d=0", "arm.B_s=0", "arm.B_e=0"])
    return arm_params(cfg, enforce_limits=False)


def integrate(arm, state, des, dt, duration):
    for _ in range(round(duration / dt)):
        state = rk4_step(arm, *state, *des, dt)
    return np.array(state)


def test_energy_is_conserved_without_torque_and_viscosity():
    arm = free_arm()
    state = (-0.5, 1.2, 1.5, -2.0)
    e0 = mechanical_energy(arm, state[1], state[2], state[3])
    energies = []
    for _ in range(200):  # 2 s at dt = 0.01
        state = rk4_step(arm, *state, 0.0, 0.0, 0.01)
        energies.append(mechanical_energy(arm, state[1], state[2], state[3]))
    assert max(abs(e - e0) for e in energies) / e0 < 1e-6


def test_rk4_converges_at_fourth_order():
    arm = arm_params(Config(), enforce_limits=False)
    start, des = (-1.0, 0.5, 0.0, 0.0), (0.2, 1.8)
    reference = integrate(arm, start, des, 2e-5, 0.5)
    errors = [
        np.abs(integrate(arm, start, des, dt, 0.5) - reference).max()
        for dt in (0.0025, 0.00125, 0.000625)
    ]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(14 < r < 19 for r in ratios), ratios  # halving dt: error / 2^4


def test_pd_control_settles_at_the_desired_posture():
    cfg = Config()
    arm = arm_params(cfg)
    state = (math.radians(-80), math.radians(20), 0.0, 0.0)
    action = (0.4, 0.7)
    for _ in range(400):  # 4 s
        state = arm_step(arm, *state, *action)
    des = (math.radians(-100 + 0.4 * 130), math.radians(0.7 * 160))
    assert state[0] == pytest.approx(des[0], abs=1e-4) and state[1] == pytest.approx(
        des[1], abs=1e-4
    )
    assert abs(state[2]) < 1e-3 and abs(state[3]) < 1e-3


def test_joint_limits_hold_and_stop_outward_motion():
    arm = arm_params(Config())
    state = (math.radians(20), math.radians(150), 20.0, 20.0)  # fast toward the upper limits
    hit = False
    for _ in range(100):
        state = arm_step(arm, *state, 1.0, 1.0)
        assert arm.shoulder_min <= state[0] <= arm.shoulder_max
        assert arm.elbow_min <= state[1] <= arm.elbow_max
        if state[1] == arm.elbow_max:
            hit = True
            assert state[3] <= 0.0
    assert hit


def test_eq24_residual_against_the_printed_equation():
    """The solved dynamics satisfy eq. 24 as printed (viscosity included) on random states,
    evaluated independently by the oracle's transcription of its forward form."""
    from test_oracle import oracle_inputs

    from terl.envs.planar_arm import joint_accelerations

    from oracle import eq24_torques

    config = Config()
    arm, oracle_arm = arm_params(config), oracle_inputs(config)[0]
    rng = np.random.default_rng(24)
    for _ in range(200):
        theta = rng.uniform([-1.8, 0.0], [0.6, 2.8])
        dtheta = rng.normal(0.0, 4.0, 2)
        q = rng.normal(0.0, 10.0, 2)
        dd = joint_accelerations(arm, theta[1], dtheta[0], dtheta[1], q[0], q[1])
        np.testing.assert_allclose(
            eq24_torques(oracle_arm, theta, dtheta, dd), q, rtol=0, atol=1e-9
        )
