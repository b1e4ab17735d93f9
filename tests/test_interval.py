"""Soundness of the interval arithmetic: enclosures contain exact (rational / high-precision)
results and densely sampled true values."""
import math
from fractions import Fraction

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from guard import interval as I

mpmath.mp.prec = 200

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
tiny_or_finite = st.one_of(finite, st.floats(min_value=-1e-300, max_value=1e-300))


def ivl(a, b):
    return (min(a, b), max(a, b))


def contains(lo, hi, exact):
    return Fraction(lo) <= exact <= Fraction(hi)


@settings(max_examples=400, deadline=None)
@given(tiny_or_finite, tiny_or_finite, tiny_or_finite, tiny_or_finite)
def test_add_sub_mul_enclose_exact_rationals(a, b, c, d):
    (al, ah), (bl, bh) = ivl(a, b), ivl(c, d)
    lo, hi = I.add(al, ah, bl, bh)
    assert contains(lo, hi, Fraction(al) + Fraction(bl))
    assert contains(lo, hi, Fraction(ah) + Fraction(bh))
    lo, hi = I.sub(al, ah, bl, bh)
    assert contains(lo, hi, Fraction(al) - Fraction(bh))
    assert contains(lo, hi, Fraction(ah) - Fraction(bl))
    lo, hi = I.mul(al, ah, bl, bh)
    for x in (al, ah):
        for y in (bl, bh):
            assert contains(lo, hi, Fraction(x) * Fraction(y))
    assert lo < hi or (lo == hi == 0.0) or lo < hi


@settings(max_examples=300, deadline=None)
@given(finite, finite, st.floats(min_value=1e-3, max_value=1e3), st.floats(min_value=1e-3, max_value=1e3))
def test_div_and_sqr_enclose_exact(a, b, c, d):
    (al, ah), (bl, bh) = ivl(a, b), ivl(c, d)
    lo, hi = I.div(al, ah, bl, bh)
    for x in (al, ah):
        for y in (bl, bh):
            assert contains(lo, hi, Fraction(x) / Fraction(y))
    lo, hi = I.sqr(al, ah)
    for x in (al, ah):
        assert contains(lo, hi, Fraction(x) ** 2)
    if al <= 0 <= ah:
        assert lo == 0.0


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-20, max_value=20), st.floats(min_value=0, max_value=8))
def test_trig_enclosures_contain_dense_samples_and_high_precision(lo, width):
    hi = lo + width
    for f, fi, mf in ((math.cos, I.icos, mpmath.cos), (math.sin, I.isin, mpmath.sin)):
        rl, rh = fi(lo, hi)
        xs = np.linspace(lo, hi, 2001)
        vals = np.array([f(x) for x in xs])
        assert vals.min() >= rl and vals.max() <= rh
        for x in (lo, hi, 0.5 * (lo + hi)):
            v = mf(mpmath.mpf(x))
            assert mpmath.mpf(rl) <= v <= mpmath.mpf(rh)


def test_trig_interval_is_tight_when_monotone():
    rl, rh = I.icos(0.1, 0.2)
    assert rh - rl < (math.cos(0.1) - math.cos(0.2)) * (1 + 1e-12) + 1e-15
    assert I.icos(-0.1, 0.1)[1] == 1.0
    assert I.isin(1.0, 2.0)[1] == 1.0
    assert I.icos(3.0, 3.3)[0] == -1.0


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=0, max_value=1), st.floats(min_value=0, max_value=1),
       st.floats(min_value=0, max_value=50), st.floats(min_value=0, max_value=50))
def test_pow01_encloses_high_precision(x1, x2, r1, r2):
    xl, xh = ivl(x1, x2)
    rl, rh = ivl(r1, r2)
    lo, hi = I.ipow01(xl, xh, rl, rh)
    assert 0.0 <= lo <= hi <= 1.0
    for x in (xl, xh, 0.5 * (xl + xh)):
        for r in (rl, rh, 0.5 * (rl + rh)):
            if x == 0.0 and r == 0.0:
                continue
            v = mpmath.power(mpmath.mpf(x), mpmath.mpf(r))
            assert mpmath.mpf(lo) <= v <= mpmath.mpf(hi)


def test_outward_rounding_is_strict_and_avoids_subnormals():
    lo, hi = I.add(0.1, 0.1, 0.2, 0.2)
    assert lo < 0.1 + 0.2 < hi
    lo, hi = I.mul(0.0, 1.0, 0.0, 1.0)
    assert lo < 0.0 and lo == -I.TINY and abs(lo) > 2.0 ** -1022  # normal, not subnormal
