"""The compiled engine's ``exp`` (D70) against glibc's.

``tests/data/glibc_exp.npz`` holds 4,100 inputs (the engine's range [-30, 0], the whole
finite range, results that overflow, that are subnormal or 0, tiny inputs, +-0, +-inf,
nan, random bit patterns) and the doubles glibc 2.36's ``exp`` (x86-64, FMA) returned for
them, called through ctypes.
"""

import ctypes
import ctypes.util
import math
from pathlib import Path

import numba
import numpy as np
import pytest

from terl import _exp
from terl._jit import REFERENCE

DATA = Path(__file__).parent / "data" / "glibc_exp.npz"

pytestmark = pytest.mark.skipif(REFERENCE, reason="reference mode: exp is math.exp itself")


@numba.njit
def exp_all(x, out):
    for i in range(x.shape[0]):
        out[i] = _exp.exp(x[i])


def exp_of(x: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    exp_all(x, out)
    return out


def ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in units in the last place between finite non-negative doubles."""
    return np.abs(a.view(np.int64) - b.view(np.int64))


def test_exp_returns_glibcs_doubles_bit_for_bit():
    data = np.load(DATA)
    x, expected = data["x"].view(np.float64), data["exp"].view(np.float64)
    got = exp_of(x)
    same = (got.view(np.uint64) == expected.view(np.uint64)) | (np.isnan(got) & np.isnan(expected))
    assert same.all(), (x[~same][:5], got[~same][:5], expected[~same][:5])
    assert np.isinf(expected).any() and (expected == 0).any() and (expected < 2.2e-308).any()


def test_exp_agrees_with_this_machines_libm_within_one_ulp():
    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    libm.exp.restype, libm.exp.argtypes = ctypes.c_double, [ctypes.c_double]
    x = np.concatenate(
        [
            np.random.default_rng(7).uniform(-745.0, 709.0, 20_000),
            np.random.default_rng(8).uniform(-30.0, 0.0, 20_000),
        ]
    )
    expected = np.array([libm.exp(v) for v in x])
    assert ulps(exp_of(x), expected).max() <= 1  # 0 where libm is glibc >= 2.28 with FMA


def test_exp_table_is_two_to_the_i_over_n():
    table = _exp.exp_table()
    i = np.arange(_exp.N, dtype=np.uint64)
    scale = (table[1::2] + (i << np.uint64(52 - _exp.EXP_TABLE_BITS))).view(np.float64)
    tail = table[0::2].view(np.float64)
    assert (np.abs(scale - 2.0 ** (i / _exp.N)) <= np.spacing(scale)).all()
    assert np.abs(tail).max() < 2.0**-53  # the scale's rounding error, relative to it
    assert (tail != 0.0).sum() == _exp.N - 1  # only 2^0 is exact


def test_exp_handles_every_special_input():
    special = np.array([0.0, -0.0, math.inf, -math.inf, math.nan, 1e-300, 710.0, -746.0, -740.0])
    got = exp_of(special)
    assert got[0] == got[1] == got[5] == 1.0
    assert got[2] == math.inf and got[3] == 0.0 and math.isnan(got[4])
    assert got[6] == math.inf and got[7] == 0.0 and 0.0 < got[8] < 2.2e-308
