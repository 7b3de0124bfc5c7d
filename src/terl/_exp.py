"""``exp`` for the compiled engine: glibc's ``exp``, bit for bit, inlined (D70).

The compiled code called ``math.exp`` through Numba's helper, the PLT and glibc's
compatibility wrapper: about 110 calls per planar step, a quarter of the step, none of
them inlined or vectorised.  :func:`exp` is the algorithm of glibc >= 2.28 (from Arm's
optimized-routines, ``sysdeps/ieee754/dbl-64/e_exp.c``) written out with the fused
multiply-adds of glibc's x86-64 FMA build (``__exp_fma``, the variant its resolver picks
on any CPU with FMA and AVX2), so it returns the same double as glibc there for every
input, special cases included (tested on frozen glibc outputs and against
``math.exp``).  Error below 0.52 ulp.

exp(x) = 2^(k/N) exp(r), with N = 128, k = round(x N / ln 2), |r| <= ln 2 / 2N:
2^(k/N) = scale (1 + tail) from a table of N entries, exp(r) - 1 from a degree-5
polynomial.

In reference mode (``TERL_REFERENCE=1``) :func:`exp` is ``math.exp``.
"""

from __future__ import annotations

import math
import struct
from decimal import Decimal, localcontext

import numpy as np

from ._jit import REFERENCE, jit

EXP_TABLE_BITS = 7
N = 1 << EXP_TABLE_BITS
INV_LN2_N = float.fromhex("0x1.71547652b82fep+7")  # N / ln 2
NEG_LN2_HI_N = float.fromhex("-0x1.62e42fefa0000p-8")  # -ln 2 / N, its leading 32 bits
NEG_LN2_LO_N = float.fromhex("-0x1.cf79abc9e3b3ap-47")  # -ln 2 / N, the rest
SHIFT = float.fromhex("0x1.8p52")  # z + SHIFT rounds z to an integer in the low bits
C2 = float.fromhex("0x1.ffffffffffdbdp-2")  # exp(r) - 1 ~ r + C2 r^2 + ... + C5 r^5
C3 = float.fromhex("0x1.555555555543cp-3")
C4 = float.fromhex("0x1.55555cf172b91p-5")
C5 = float.fromhex("0x1.1111167a4d017p-7")
TWO_1009 = float.fromhex("0x1p1009")
TWO_M1022 = float.fromhex("0x1p-1022")


def _bits(x: float) -> int:
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def exp_table() -> np.ndarray:
    """glibc's ``__exp_data.tab``: for i < N, [2i] the bits of tail_i = (2^(i/N) - s_i) / s_i
    and [2i + 1] the bits of s_i = 2^(i/N) (rounded) minus i << (52 - EXP_TABLE_BITS)."""
    table = np.empty(2 * N, dtype=np.uint64)
    with localcontext() as ctx:
        ctx.prec = 60
        for i in range(N):
            exact = Decimal(2) ** (Decimal(i) / N)
            s = float(exact)
            table[2 * i] = _bits(float((exact - Decimal(s)) / Decimal(s)))
            table[2 * i + 1] = (_bits(s) - (i << (52 - EXP_TABLE_BITS))) % (1 << 64)
    return table


TABLE = exp_table()

if REFERENCE:
    exp = math.exp
else:
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def fma(typingctx, a, b, c):
        """a b + c, rounded once (LLVM's ``llvm.fma.f64``)."""

        def codegen(context, builder, signature, args):
            d = ir.DoubleType()
            f = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(d, [d, d, d]), "llvm.fma.f64"
            )
            return builder.call(f, args)

        return types.float64(types.float64, types.float64, types.float64), codegen

    @intrinsic
    def as_uint64(typingctx, x):
        """The bits of the double ``x``."""

        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir.IntType(64))

        return types.uint64(types.float64), codegen

    @intrinsic
    def as_double(typingctx, u):
        """The double whose bits are ``u``."""

        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir.DoubleType())

        return types.float64(types.uint64), codegen

    U = np.uint64

    @jit(inline=True)
    def _special_case(tmp, sbits, ki):
        """|x| near or beyond the range where 2^(k/N) is a normal double."""
        if (ki & U(0x80000000)) == 0:  # k > 0: the scale's exponent may overflow
            scale = as_double(sbits - (U(1009) << U(52)))
            return TWO_1009 * fma(scale, tmp, scale)
        scale = as_double(sbits + (U(1022) << U(52)))  # k < 0: subnormal results
        scaled_tmp = scale * tmp
        y = scale + scaled_tmp
        if y < 1.0:  # round to the subnormal precision once, not twice
            lo = scale - y + scaled_tmp
            hi = 1.0 + y
            lo = 1.0 - hi + y + lo
            y = (hi + lo) - 1.0
            if y == 0.0:
                y = 0.0  # not -0.0
        return TWO_M1022 * y

    @jit(inline=True)
    def exp(x):
        """e^x, the same double as glibc's x86-64 FMA ``exp``."""
        ux = as_uint64(x)
        abstop = (ux >> U(52)) & U(0x7FF)
        if abstop - U(0x3C9) > U(0x3E):  # |x| < 2^-54 or |x| >= 512 (unsigned wrap)
            if abstop < U(0x3C9):
                return 1.0 + x
            if abstop >= U(0x409):  # |x| >= 1024
                if ux == U(0xFFF0000000000000):  # -inf
                    return 0.0
                if abstop >= U(0x7FF):  # inf or nan
                    return 1.0 + x
                return 0.0 if (ux >> U(63)) else math.inf
            abstop = U(0)  # 512 <= |x| < 1024: the special case below
        kd = fma(INV_LN2_N, x, SHIFT)
        ki = as_uint64(kd)
        kd -= SHIFT
        r = fma(kd, NEG_LN2_LO_N, fma(kd, NEG_LN2_HI_N, x))
        idx = U(2) * (ki & U(N - 1))
        tail = as_double(TABLE[idx])
        sbits = TABLE[idx + U(1)] + (ki << U(52 - EXP_TABLE_BITS))
        r2 = r * r
        tmp = fma(r2 * r2, fma(r, C5, C4), fma(fma(r, C3, C2), r2, tail + r))
        if abstop == 0:
            return _special_case(tmp, sbits, ki)
        scale = as_double(sbits)
        return fma(scale, tmp, scale)
