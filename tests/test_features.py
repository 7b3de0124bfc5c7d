"""Eq. 1 features: normalisation, and the truncation's stated error bound."""

import math

import numpy as np
import pytest

from terl.kernel.features import features, make_grid

LOW = np.radians([-100.0, 0.0])
HIGH = np.radians([30.0, 160.0])


def run_features(grid, theta):
    D = grid.n_features
    idx, val = np.zeros(D, np.int64), np.zeros(D)
    nnz = features(
        grid,
        np.asarray(theta, float),
        np.zeros(2),
        np.zeros((3, 2), np.int64),
        np.zeros((2, grid.n_per_dim)),
        idx,
        val,
    )
    dense = np.zeros(D)
    dense[idx[:nnz]] = val[:nnz]
    return dense, nnz


def exact_eq1(grid, theta, squared=False):
    s = (np.asarray(theta) - grid.offset) * grid.scale
    c = grid.centres()
    points = np.stack(np.meshgrid(c[0], c[1], indexing="ij"), -1).reshape(-1, 2)
    d2 = ((points - s) ** 2).sum(-1)
    expo = (d2 if squared else np.sqrt(d2)) / grid.sigma2
    f = np.exp(-(expo - expo.min()))
    return f / f.sum()


@pytest.mark.parametrize(
    "units,sigma2,squared",
    [
        ("degrees", 1.0, False),
        ("degrees", 40.0, True),
        ("radians", 0.1, False),
        ("unit", 0.05, False),
    ],
)
def test_truncated_features_within_bound_of_exact(units, sigma2, squared, rng):
    tol = 1e-12
    grid = make_grid(LOW, HIGH, 21, units, sigma2, squared, tol)
    for _ in range(20):
        theta = LOW + rng.random(2) * (HIGH - LOW)
        f, _nnz = run_features(grid, theta)
        exact = exact_eq1(grid, theta, squared)
        assert f.sum() == pytest.approx(1.0, abs=1e-12)
        bound = grid.n_features * tol
        assert np.abs(f - exact).max() <= bound  # the documented error bound
        assert (exact[f == 0] < tol).all()


def test_literal_features_are_nearly_one_hot_and_sparse():
    grid = make_grid(LOW, HIGH, 21, "degrees", 1.0, False, 1e-12)
    f, nnz = run_features(grid, np.radians([-35.0, 80.0]))  # exactly on a centre
    assert f.max() > 0.99 and nnz < 100  # of D = 441


def test_zero_tolerance_is_dense_and_exact(rng):
    grid = make_grid(LOW, HIGH, 21, "degrees", 1.0, False, 0.0)
    theta = LOW + rng.random(2) * (HIGH - LOW)
    f, nnz = run_features(grid, theta)
    assert nnz == 441 and math.isinf(grid.log_inv_tolerance)
    np.testing.assert_allclose(f, exact_eq1(grid, theta), rtol=1e-12, atol=1e-300)


def test_four_dimensional_grid_within_bound(rng):  # the iCub's 8^4 features
    low, high = np.radians([-80.0, 10.0, -10.0, 20.0]), np.radians([-15.0, 110.0, 75.0, 85.0])
    tol = 1e-12
    grid = make_grid(low, high, 8, "degrees", 1.0, False, tol)
    for _ in range(5):
        theta = low + rng.random(4) * (high - low)
        idx, val = np.zeros(grid.n_features, np.int64), np.zeros(grid.n_features)
        nnz = features(
            grid, theta, np.zeros(4), np.zeros((3, 4), np.int64), np.zeros((4, 8)), idx, val
        )
        f = np.zeros(grid.n_features)
        f[idx[:nnz]] = val[:nnz]
        c = grid.centres()
        points = np.stack(np.meshgrid(*c, indexing="ij"), -1).reshape(-1, 4)
        expo = np.sqrt(((points - np.degrees(theta)) ** 2).sum(-1))
        exact = np.exp(-(expo - expo.min()))
        exact /= exact.sum()
        assert nnz < grid.n_features and np.abs(f - exact).max() <= grid.n_features * tol
