"""State features: normalised Gaussian basis functions on a grid (eq. 1).

The literal features of eq. 1 use the *unsquared* distance in degrees with
sigma_f^2 = 1 on a 21 x 21 grid (8^4 in 3D): they are nearly one-hot.  Computing
all D of them each step costs more than the rest of the agent, so
:func:`features` computes only those whose unnormalised value is at least
``tolerance`` times the largest one and sets the others to zero.

Error bound (checked by a test): every dropped feature has a true value
below ``tolerance``, their total mass is below ``D * tolerance``, and each kept
feature differs from its exact value by at most a relative ``D * tolerance``.
``tolerance = 0`` keeps every feature (the dense, exact eq. 1).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._exp import exp
from .._jit import jit


class FeatureGrid(NamedTuple):
    """Regular grid of preferred states ``s_d`` and the width of eq. 1."""

    start: np.ndarray  #: (I,) first centre per input dimension, in feature units
    spacing: np.ndarray  #: (I,) distance between neighbouring centres, in feature units
    n_per_dim: int  #: centres per dimension (D = n_per_dim ** I)
    offset: np.ndarray  #: (I,) joint angle [rad] mapped to feature unit 0
    scale: np.ndarray  #: (I,) feature units per radian
    sigma2: float  #: sigma_f^2 of eq. 1, in feature units (or units^2 when squared)
    squared: bool  #: use ||s - s_d||^2 instead of the literal ||s - s_d||
    log_inv_tolerance: float  #: -ln(tolerance); inf keeps every feature

    @property
    def n_features(self) -> int:
        return self.n_per_dim ** len(self.start)

    def centres(self) -> np.ndarray:
        """(I, n) grid coordinates of the centres, in feature units."""
        return self.start[:, None] + self.spacing[:, None] * np.arange(self.n_per_dim)


def make_grid(low, high, n_per_dim, units, sigma2, squared, tolerance) -> FeatureGrid:
    """Grid of ``n_per_dim`` centres per joint over the joint box ``[low, high]`` (rad).

    ``units``: ``"degrees"`` (literal), ``"radians"`` or ``"unit"`` (each joint
    range mapped onto [0, 1]).
    """
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    if units == "degrees":
        scale = np.full(low.shape, 180.0 / math.pi)
        offset = np.zeros_like(low)
    elif units == "radians":
        scale = np.ones_like(low)
        offset = np.zeros_like(low)
    elif units == "unit":
        scale = 1.0 / (high - low)
        offset = low.copy()
    else:
        raise ValueError(
            f"features.units = {units!r} is not allowed: use 'degrees', 'radians' or 'unit'"
        )
    start = (low - offset) * scale
    spacing = (high - low) * scale / (n_per_dim - 1)
    log_inv_tol = math.inf if tolerance == 0.0 else -math.log(tolerance)
    return FeatureGrid(
        start, spacing, int(n_per_dim), offset, scale, float(sigma2), bool(squared), log_inv_tol
    )


@jit(inline=True)
def _exponent(squared, sigma2, sum_sq):
    """The exponent of eq. 1 for a squared Euclidean distance ``sum_sq``."""
    if squared:
        return sum_sq / sigma2
    return math.sqrt(sum_sq) / sigma2


@jit(inline=True)
def features(grid, theta, s, window, offsets, index, value):
    """Eq. 1: f_d = exp(-||s - s_d|| / sigma_f^2) / sum_d' exp(-||s - s_d'|| / sigma_f^2).

    ``theta`` holds the joint angles [rad]; ``s`` (I,), ``window`` (3, I) and
    ``offsets`` (I, n) are scratch.  Writes the non-negligible features as
    ``index[:nnz]`` (flat, row-major over the grid) and ``value[:nnz]`` and
    returns ``nnz``.
    """
    n_dims = grid.start.shape[0]
    n = grid.n_per_dim
    nearest_sq = 0.0
    for i in range(n_dims):
        s[i] = (theta[i] - grid.offset[i]) * grid.scale[i]
        k = min(max(round((s[i] - grid.start[i]) / grid.spacing[i]), 0), n - 1)
        nearest_sq += (s[i] - grid.start[i] - k * grid.spacing[i]) ** 2
    # The nearest grid point carries the largest feature; a centre whose
    # distance along one dimension alone exceeds `radius` is below the tolerance.
    e_min = _exponent(grid.squared, grid.sigma2, nearest_sq)
    limit = e_min + grid.log_inv_tolerance
    radius = limit * grid.sigma2 if not grid.squared else math.sqrt(limit * grid.sigma2)
    for i in range(n_dims):
        lo = 0
        hi = n - 1
        if math.isfinite(radius):
            lo = max(lo, math.ceil((s[i] - radius - grid.start[i]) / grid.spacing[i]))
            hi = min(hi, math.floor((s[i] + radius - grid.start[i]) / grid.spacing[i]))
        window[0, i] = lo
        window[1, i] = hi
        window[2, i] = lo  # running multi-index
        for k in range(lo, hi + 1):
            offsets[i, k - lo] = (s[i] - grid.start[i] - k * grid.spacing[i]) ** 2
    # the window row by row: the leading dimensions' share of the squared distance and of
    # the flat index once per row, the last dimension's terms added in the inner loop (the
    # same sums, in the same order, as term by term over all dimensions)
    last = n_dims - 1
    nnz = 0
    total = 0.0
    while True:
        row_sq = 0.0
        row_flat = 0
        for i in range(last):
            row_sq += offsets[i, window[2, i] - window[0, i]]
            row_flat = row_flat * n + window[2, i]
        row_flat *= n
        # the row's exponents first, into value[nnz:] (a loop without branches or calls),
        # then the kept ones compacted in place (they are written at or before where read)
        first, width = window[0, last], window[1, last] - window[0, last] + 1
        for k in range(width):
            value[nnz + k] = _exponent(grid.squared, grid.sigma2, row_sq + offsets[last, k])
        kept = nnz
        for k in range(width):
            expo = value[nnz + k]
            if expo <= limit:
                f = exp(e_min - expo)  # shifted by the minimum: no underflow
                index[kept] = row_flat + first + k
                value[kept] = f
                total += f
                kept += 1
        nnz = kept
        # advance the multi-index of the leading dimensions, the last of them fastest
        i = last - 1
        while i >= 0:
            window[2, i] += 1
            if window[2, i] <= window[1, i]:
                break
            window[2, i] = window[0, i]
            i -= 1
        if i < 0:
            break
    for k in range(nnz):
        value[k] /= total
    return nnz
