"""One test per equation of the agent (eqs. 3, 6, 7, 12-17, 19-23)."""

import math

import numpy as np
import pytest

from terl.kernel import equations as T


def test_prior_is_softmax_and_sums_to_one(rng):  # eqs. 3 and 9
    w = rng.normal(size=10) * 0.05
    g = np.zeros(10)
    T.prior(w, 0.01, g)
    expected = np.exp(w / 0.01) / np.exp(w / 0.01).sum()
    assert g.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(g, expected, rtol=1e-12)
    T.prior(np.zeros(10), 0.01, g)  # zero gating weights: uniform priors
    np.testing.assert_allclose(g, 0.1)


def test_prior_survives_large_weights():
    g = np.zeros(3)
    T.prior(np.array([50.0, 49.0, -50.0]), 0.01, g)  # exp(5000) would overflow
    assert np.isfinite(g).all() and g[0] == pytest.approx(1.0)


def test_posterior_sums_to_one_and_moves_toward_the_closer_expert():  # eqs. 14-15
    a_E = np.array([[0.2, 0.3], [0.8, 0.9], [0.5, 0.5]])
    a = np.array([0.25, 0.3])  # executed action: closest to expert 0
    g = np.array([0.2, 0.5, 0.3])
    lik, h = np.zeros(3), np.zeros(3)
    T.actor_likelihood(a, a_E, 0.5, np.ones(2), lik)
    assert lik[0] == pytest.approx(math.exp(-(0.05**2) / 1.0))
    T.posterior(lik, g, h)
    assert h.sum() == pytest.approx(1.0, abs=1e-12)
    assert h[0] > g[0] and h[1] < g[1]


def test_eq14_in_the_plants_units_weights_each_entry_by_its_span():  # D75's gating_distance
    a_E = np.array([[0.2, 0.3], [0.5, 0.1]])
    a = np.array([0.25, 0.2])
    span = np.array([math.radians(130.0), math.radians(160.0)])  # the planar joint box
    lik = np.zeros(2)
    T.actor_likelihood(a, a_E, 0.5, span**2, lik)
    for e in range(2):  # ||a - a_e||^2 in radians of desired angle
        sq = sum((span[j] * (a[j] - a_E[e, j])) ** 2 for j in range(2))
        assert lik[e] == pytest.approx(math.exp(-sq / 1.0), rel=1e-12)


def test_critic_posterior_favours_small_td_errors():  # eqs. 19-20
    td = np.array([0.0, 0.5, -1.0])
    g = np.full(3, 1 / 3)
    lik, h = np.zeros(3), np.zeros(3)
    T.critic_likelihood(td, 0.5, lik)
    np.testing.assert_allclose(lik, np.exp(-(td**2) / 1.0))
    T.posterior(lik, g, h)
    assert h.sum() == pytest.approx(1.0) and h[0] > h[1] > h[2]


def test_gating_update_follows_td_sign():  # eq. 16
    g = np.array([0.5, 0.5])
    h = np.array([0.8, 0.2])
    w = np.zeros(2)
    T.gating_update(w, 3.0 * 0.1, h, g)
    np.testing.assert_allclose(w, [0.09, -0.09])
    w[:] = 0
    T.gating_update(w, 3.0 * -0.1, h, g)  # negative TD error: opposite direction
    np.testing.assert_allclose(w, [-0.09, 0.09])


def test_learning_responsibility_eq17_values():
    g = np.array([0.05, 0.3, 0.1, 0.02, 0.4, 0.01, 0.03, 0.04, 0.025, 0.025])
    out = np.zeros(10)
    T.learning_responsibility(g, np.zeros(10, bool), np.arange(10), 6.0, 4, True, out)
    ranked = out[np.argsort(-g, kind="stable")]
    np.testing.assert_allclose(np.round(ranked, 3), [0.834, 0.139, 0.023, 0.004, 0, 0, 0, 0, 0, 0])
    assert out.sum() == pytest.approx(1.0)


def test_learning_responsibility_ties_and_freezing():
    g = np.full(5, 0.2)  # a new task: all priors equal
    tie = np.array([3, 0, 4, 1, 2])
    out = np.zeros(5)
    T.learning_responsibility(g, np.zeros(5, bool), tie, 6.0, 4, True, out)
    assert np.argmax(out) == 1 and out[2] == 0.0  # tie order decides; rank 4 gets 0
    frozen = np.array([False, True, False, False, False])
    T.learning_responsibility(g, frozen, tie, 6.0, 4, True, out)
    assert out[1] == 0.0 and np.argmax(out) == 3 and out[2] > 0  # docs/spec.md §3.4
    T.learning_responsibility(g, frozen, tie, 6.0, 4, False, out)
    assert out[1] == 0.0 and out[3] == pytest.approx(1 / 6 / sum(6.0**-r for r in range(4)))


def test_td_error_at_start_middle_and_end():  # eqs. 12-13
    assert T.td_error(0, False, 1.0, 0.7, 0.3, 0.99) == 0.0
    assert T.td_error(5, False, 0.0, 0.7, 0.3, 0.99) == pytest.approx(0.99 * 0.7 - 0.3)
    assert T.td_error(9, True, 1.0, 0.7, 0.3, 0.99) == pytest.approx(1.0 - 0.3)


def test_noise_filter_and_schedule():  # eq. 23 and u_t
    a_N = np.zeros(2)
    draws = np.random.default_rng(5).random(2)
    T.noise_step(a_N, 0.01, 10.0, np.random.default_rng(5))
    np.testing.assert_allclose(a_N, 0.01 * 10.0 * (2 * draws - 1))
    u = 0.95
    assert T.exploitation_level(100, u, 0.95, 0.03, 100) == 0.95
    assert T.exploitation_level(101, u, 0.95, 0.03, 100) == pytest.approx(0.95 * 0.97)


def test_executed_action_eq7_and_centred_noise():
    a_A, a_N, out = np.array([0.6, 0.2]), np.array([0.4, -0.5]), np.zeros(2)
    T.executed_action(a_A, a_N, 0.9, False, out)  # eq. 7
    np.testing.assert_allclose(out, [0.9 * 0.6 + 0.1 * 0.4, max(0.9 * 0.2 - 0.05, 0)])
    T.executed_action(a_A, a_N, 0.9, True, out)  # docs/spec.md §3.2
    np.testing.assert_allclose(out, [0.64, 0.15])
    T.executed_action(a_A, np.array([9.0, -9.0]), 0.0, True, out)
    np.testing.assert_allclose(out, [1.0, 0.0])  # clipped to [0, 1]


def test_expert_forward_and_mixture(rng):  # eqs. 4-6, 10-11
    W = rng.normal(size=(3, 2, 5))
    b = rng.normal(size=(3, 2))
    f = np.array([0.1, 0.0, 0.6, 0.3, 0.0])
    index, value = np.array([0, 2, 3]), f[[0, 2, 3]]
    a_E = np.zeros((3, 2))
    T.expert_actions(feature_major(W), b, index, value, 3, a_E)  # stored as [d, e, j]
    np.testing.assert_allclose(a_E, 1 / (1 + np.exp(-(W @ f + b))))
    g = np.array([0.2, 0.5, 0.3])
    a = np.zeros(2)
    T.mix_actions(g, a_E, a)
    np.testing.assert_allclose(a, g @ a_E)
    Wc, bc, v_E = rng.normal(size=(3, 5)), rng.normal(size=3), np.zeros(3)
    T.critic_values(feature_major(Wc), bc, index, value, 3, v_E)
    np.testing.assert_allclose(v_E, Wc @ f + bc)
    assert T.mix_values(g, v_E) == pytest.approx(g @ v_E)


def feature_major(W):
    """The stored layout (terl.kernel.equations.AgentState) of paper-indexed expert weights."""
    return np.ascontiguousarray(np.moveaxis(W, -1, 0))


def test_expert_updates():  # eqs. 18 and 22
    stored, b = np.zeros((4, 2, 2)), np.zeros((2, 2))
    W = stored.transpose(1, 2, 0)  # the paper's w^A_ejd, a view of the stored weights
    a_E = np.array([[0.5, 0.5], [0.3, 0.7]])
    a = np.array([0.6, 0.4])
    index, value = np.array([1, 3]), np.array([0.25, 0.75])
    g_L = np.array([0.8, 0.0])
    T.actor_expert_update(stored, b, 1.2 * 0.5, g_L, a, a_E, index, value, 2, True)
    m = (a - a_E[0]) * a_E[0] * (1 - a_E[0])
    np.testing.assert_allclose(W[0][:, [1, 3]], 0.6 * 0.8 * np.outer(m, value))
    np.testing.assert_allclose(b[0], 0.6 * 0.8 * m)
    assert not W[1].any() and not b[1].any()  # g^L = 0: no change
    stored_c, bc = np.zeros((4, 2)), np.zeros(2)
    Wc = stored_c.T
    T.critic_expert_update(stored_c, bc, 0.012, np.array([0.5, 2.0]), g_L, index, value, 2, False)
    np.testing.assert_allclose(Wc[0, [1, 3]], 0.012 * 0.5 * 0.8 * value)
    assert not bc.any() and not Wc[1].any()


def test_logistic_is_stable_for_any_potential():  # eq. 5, against scipy's expit
    from scipy.special import expit

    for p in (-1e4, -745.5, -710.0, -30.0, -1e-3, 0.0, 2.0, 30.0, 710.0, 1e4):
        assert T.logistic(p) == pytest.approx(expit(p), rel=1e-14, abs=1e-300)
