"""exp, tanh, atan2 and acos in the kernel, built from IEEE basic operations.

Why not ``ti.exp`` and the like: on the CPU they call whichever maths library and vector width
the host offers, so one command gave other last bits on a Zen 5 (AVX-512) than on a Zen 3; on
Vulkan, SPIR-V's GLSL.std.450 set has them for 16- and 32-bit floats only, so an f64 kernel did
not compile. These use only +, -, *, /, sqrt, floor, comparisons and an exact power-of-two
scaling, which IEEE 754 rounds the same way on every CPU and GPU. Constants and the method are
`taichi_vox.portable_math`'s; accuracy within 2 ulp (tests/kernels/test_ieee_math.py).
"""
from types import SimpleNamespace

import taichi as ti

from .. import portable_math as pm


def build_ieee_math(real):
    bits = 64 if real == ti.f64 else 32
    exp_coeffs = pm.taylor_exp_coefficients(pm.exp_terms(bits))
    atan_coeffs = pm.atan_coefficients(pm.atan_terms(bits))
    # exp's input beyond these gives inf or 0 by itself: the clamp keeps k's scaling in range
    x_max, x_min = (710.0, -746.0) if bits == 64 else (89.0, -104.0)
    tanh_one = 22.0 if bits == 64 else 9.0  # tanh rounds to 1 from here on

    @ti.func
    def pow2(n):
        """2**n for an integer n within the normal exponents, exactly (built from its bits)."""
        v = real(0.0)
        if ti.static(bits == 64):
            v = ti.bit_cast(ti.cast(n + 1023, ti.i64) << 52, ti.f64)
        else:
            v = ti.bit_cast(ti.cast(n + 127, ti.i32) << 23, ti.f32)
        return v

    @ti.func
    def reduce(x):
        """k and r with x = k ln2 + r, |r| <= ln2/2 (Cody-Waite: k LN2_HI is exact)."""
        k = ti.floor(x * real(pm.INV_LN2) + real(0.5))
        r = (x - k * real(pm.LN2_HI)) - k * real(pm.LN2_LO)
        return k, r

    @ti.func
    def expm1_reduced(r):
        """exp(r) - 1 for |r| <= ln2/2 by its Taylor series (Horner), r first for accuracy."""
        acc = real(exp_coeffs[-1])
        for i in ti.static(range(len(exp_coeffs) - 2, 1, -1)):
            acc = acc * r + real(exp_coeffs[i])
        return r + r * r * acc

    @ti.func
    def exp(x):
        y = x
        if x == x:  # NaN passes through
            k, r = reduce(ti.min(ti.max(x, real(x_min)), real(x_max)))
            n = ti.cast(k, ti.i32)
            half = n // 2  # two scalings keep each factor a normal number near over- and underflow
            y = (real(1.0) + expm1_reduced(r)) * pow2(half) * pow2(n - half)
        return y

    @ti.func
    def expm1(x):
        """exp(x) - 1 for 0 <= x <= 2 * tanh_one, accurate near 0 (tanh's building block)."""
        k, r = reduce(x)
        em = expm1_reduced(r)
        y = em
        if k != 0:
            s = pow2(ti.cast(k, ti.i32))
            y = s * em + (s - real(1.0))
        return y

    @ti.func
    def tanh(x):
        a = ti.abs(x)
        t = real(1.0)
        if a < real(tanh_one):
            e = expm1(real(2.0) * a)
            t = e / (e + real(2.0))
        if not (x == x):
            t = x
        return ti.select(x < 0, -t, t)

    @ti.func
    def atan_reduced(u):
        """atan(u) for |u| <= tan(pi/16) by its odd Taylor series."""
        u2 = u * u
        acc = real(atan_coeffs[-1])
        for i in ti.static(range(len(atan_coeffs) - 2, -1, -1)):
            acc = acc * u2 + real(atan_coeffs[i])
        return u * acc

    @ti.func
    def atan_unit(z):
        """atan(z) for 0 <= z <= 1: atan z = theta + atan((z - t)/(1 + z t)), t = tan theta,
        with theta the nearest of 0, pi/8, pi/4."""
        a = real(0.0)
        if z <= real(pm.TAN_PI_16):
            a = atan_reduced(z)
        elif z <= real(pm.TAN_3PI_16):
            t = real(pm.TAN_PI_8)
            a = real(pm.PI_8) + atan_reduced((z - t) / (real(1.0) + z * t))
        else:
            a = real(pm.PI_4) + atan_reduced((z - real(1.0)) / (z + real(1.0)))
        return a

    @ti.func
    def atan2(y, x):
        """C's atan2 for finite arguments (atan2(0, 0) = 0; a negative zero y counts as +0)."""
        ax = ti.abs(x)
        ay = ti.abs(y)
        lo = ti.min(ax, ay)
        hi = ti.max(ax, ay)
        z = real(0.0)
        if hi > 0:
            z = lo / hi
        a = atan_unit(z)
        if ay > ax:
            a = real(pm.PI_2) - a
        if x < 0:
            a = real(pm.PI) - a
        return ti.select(y < 0, -a, a)

    @ti.func
    def acos(x):
        """acos on [-1, 1] as atan2(sqrt((1 - x)(1 + x)), x): no cancellation near +-1."""
        return atan2(ti.sqrt((real(1.0) - x) * (real(1.0) + x)), x)

    return SimpleNamespace(exp=exp, expm1=expm1, tanh=tanh, atan2=atan2, acos=acos, pow2=pow2)
