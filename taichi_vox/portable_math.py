"""Elementary functions built from IEEE basic operations, so their results depend on the inputs
alone (not on the CPU, its vector width, or the maths library it loads).

Why: numpy's ``log``/``exp``/``tanh`` pick a SIMD implementation by CPU (AVX-512 and AVX2 give
different last bits: measured with ``NPY_DISABLE_CPU_FEATURES``), and so do LLVM's and libm's.
One last bit in a selection weight or a friction force decides which robots an AFPO run keeps
over 10,000 generations. Additions, multiplications, divisions, square roots, floor and exact
scalings by powers of two are correctly rounded by IEEE 754 everywhere, so functions made of
those alone, in a fixed order, give the same bits on every machine.

This module holds the constants shared with the kernel's versions (`kernels.ieee_math`) and the
host's own (numpy): the logarithm of AFPO's rank weights and the diversity's entropy. Accuracy:
within 2 ulp of the exact value (tests/test_portable_math.py holds them against mpmath).
"""
from __future__ import annotations

import numpy as np

# ln 2 split for Cody-Waite range reduction: LN2_HI has 16 significant bits, so k * LN2_HI is
# exact for |k| < 2**37 in f64 and |k| < 2**8 in f32; LN2_LO = ln 2 - LN2_HI, rounded.
LN2_HI = float.fromhex("0x1.62e4000000000p-1")
LN2_LO = float.fromhex("0x1.7f7d1cf79abcap-20")
LN2 = float.fromhex("0x1.62e42fefa39efp-1")
INV_LN2 = float.fromhex("0x1.71547652b82fep+0")
# atan's reduction: tan(pi/8) rounded (atan of it rounds to pi/8), and the interval ends
# tan(pi/16) and tan(3 pi/16) where the nearest reduction point changes.
TAN_PI_8 = float.fromhex("0x1.a827999fcef32p-2")
TAN_PI_16 = float.fromhex("0x1.975f5e0553158p-3")
TAN_3PI_16 = float.fromhex("0x1.561b82ab7f990p-1")
PI = float.fromhex("0x1.921fb54442d18p+1")
PI_2 = float.fromhex("0x1.921fb54442d18p+0")
PI_4 = float.fromhex("0x1.921fb54442d18p-1")
PI_8 = float.fromhex("0x1.921fb54442d18p-2")


def exp_terms(bits: int) -> int:
    """Taylor terms of exp(r) - 1 - r past r**2/2 ... for |r| <= ln2/2 to reach the precision
    (f64: 13th degree, f32: 7th)."""
    return 13 if bits == 64 else 7


def atan_terms(bits: int) -> int:
    """Odd Taylor terms of atan(u) for |u| <= tan(pi/16) (f64: 12, f32: 6)."""
    return 12 if bits == 64 else 6


def taylor_exp_coefficients(degree: int) -> list[float]:
    """1/n! for n = 0..degree (each a correctly rounded division of exact integers)."""
    out, fact = [], 1
    for n in range(degree + 1):
        fact = fact * n if n else 1
        out.append(1.0 / fact)
    return out


def atan_coefficients(terms: int) -> list[float]:
    """(-1)**n / (2n+1), n = 0..terms-1: atan(u) = u * sum_n c_n u**(2n)."""
    return [(-1.0) ** n / (2 * n + 1) for n in range(terms)]


def atanh_coefficients(terms: int) -> list[float]:
    """1 / (2n+1), n = 0..terms-1: atanh(s) = s * sum_n c_n s**(2n)."""
    return [1.0 / (2 * n + 1) for n in range(terms)]


LOG_TERMS = 12  # |s| <= 3 - 2 sqrt(2) = 0.1716: s**22 / 23 < 2**-56
_LOG_COEFFS = atanh_coefficients(LOG_TERMS)
_SQRT_HALF = float.fromhex("0x1.6a09e667f3bcdp-1")


def log(x) -> np.ndarray:
    """Natural logarithm (float64), elementwise; 0 -> -inf, negative or NaN -> NaN, inf -> inf.

    x = m 2**e with m in [sqrt(1/2), sqrt(2)); log m = 2 atanh(s), s = (m - 1)/(m + 1)."""
    x = np.asarray(x, dtype=np.float64)
    m, e = np.frexp(x)  # exact: m in [0.5, 1)
    low = m < _SQRT_HALF
    m = np.where(low, m * 2.0, m)
    e = (e - low).astype(np.float64)
    s = (m - 1.0) / (m + 1.0)
    s2 = s * s
    acc = np.full_like(s, _LOG_COEFFS[-1])
    for c in reversed(_LOG_COEFFS[:-1]):
        acc = acc * s2 + c
    with np.errstate(invalid="ignore"):
        out = e * LN2_HI + (e * LN2_LO + 2.0 * s * acc)
        out = np.where(x == 0, -np.inf, out)
        out = np.where(np.isinf(x) & (x > 0), np.inf, out)
        out = np.where((x < 0) | np.isnan(x), np.nan, out)
    return out


def log2(x) -> np.ndarray:
    """Base-2 logarithm: `log` divided by ln 2 (one more correctly rounded operation)."""
    return log(x) / LN2
