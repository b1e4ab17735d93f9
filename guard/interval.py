"""Sound interval arithmetic on pairs of floats, compiled with numba.

Every bound is widened outward after it is computed, so an enclosure computed here
contains the exact real result (docs/design.md §3). Widening is ``x ± max(|x|·2⁻⁵¹, 2⁻⁹⁰⁰)``:
at least one ulp for basic operations (which round to nearest, error ≤ ½ ulp), and the
absolute floor keeps results out of the subnormal range, where every later operation
would run ~5× slower (docs/design.md §10). Library ``sin``/``cos``/``exp``/``log`` (glibc, < 1 ulp)
are widened by ``2⁻⁴⁹`` relative (≥ 4 ulp).

An interval is passed as two floats ``lo, hi`` and returned as a tuple ``(lo, hi)``.
"""
from __future__ import annotations

import math

from numba import njit

__all__ = ["dn", "up", "add", "sub", "mul", "sqr", "div", "scale", "neg", "icos", "isin",
           "ipow01", "hull", "REL", "REL_LIB", "TINY"]

REL = 2.0 ** -51
REL_LIB = 2.0 ** -49
TINY = 2.0 ** -900
TWO_PI = 2.0 * math.pi
# Slack when deciding whether an extremum of sin/cos lies inside an interval: deciding
# "yes" wrongly only widens the result to ±1, which is always sound.
_TRIG_SLACK = 1e-9


@njit(cache=True, inline="always")
def dn(x):
    return x - max(abs(x) * REL, TINY)


@njit(cache=True, inline="always")
def up(x):
    return x + max(abs(x) * REL, TINY)


@njit(cache=True, inline="always")
def dn_lib(x):
    return x - max(abs(x) * REL_LIB, TINY)


@njit(cache=True, inline="always")
def up_lib(x):
    return x + max(abs(x) * REL_LIB, TINY)


@njit(cache=True, inline="always")
def add(al, ah, bl, bh):
    return dn(al + bl), up(ah + bh)


@njit(cache=True, inline="always")
def sub(al, ah, bl, bh):
    return dn(al - bh), up(ah - bl)


@njit(cache=True, inline="always")
def neg(al, ah):
    return -ah, -al


@njit(cache=True, inline="always")
def mul(al, ah, bl, bh):
    p1 = al * bl
    p2 = al * bh
    p3 = ah * bl
    p4 = ah * bh
    return dn(min(min(p1, p2), min(p3, p4))), up(max(max(p1, p2), max(p3, p4)))


@njit(cache=True, inline="always")
def scale(c, al, ah):
    """Exact float ``c`` times an interval."""
    if c >= 0.0:
        return dn(c * al), up(c * ah)
    return dn(c * ah), up(c * al)


@njit(cache=True, inline="always")
def sqr(al, ah):
    # A square is never negative: clamping the widened lower bound at 0 stays sound.
    if al >= 0.0:
        return max(0.0, dn(al * al)), up(ah * ah)
    if ah <= 0.0:
        return max(0.0, dn(ah * ah)), up(al * al)
    m = max(-al, ah)
    return 0.0, up(m * m)


@njit(cache=True, inline="always")
def div(al, ah, bl, bh):
    """``[a] / [b]`` for ``0 ∉ [b]`` (the caller guarantees it)."""
    p1 = al / bl
    p2 = al / bh
    p3 = ah / bl
    p4 = ah / bh
    return dn(min(min(p1, p2), min(p3, p4))), up(max(max(p1, p2), max(p3, p4)))


@njit(cache=True, inline="always")
def hull(al, ah, bl, bh):
    return min(al, bl), max(ah, bh)


@njit(cache=True)
def _contains_phase(lo, hi, phase):
    """Whether some ``phase + 2kπ`` may lie in ``[lo, hi]`` (errs toward True)."""
    k = math.floor((hi - phase + _TRIG_SLACK) / TWO_PI)
    return phase + k * TWO_PI >= lo - _TRIG_SLACK - 1e-15 * abs(k)


@njit(cache=True)
def icos(lo, hi):
    if not (hi - lo < TWO_PI):
        return -1.0, 1.0
    c1 = math.cos(lo)
    c2 = math.cos(hi)
    rl = dn_lib(min(c1, c2))
    rh = up_lib(max(c1, c2))
    if _contains_phase(lo, hi, 0.0):
        rh = 1.0
    if _contains_phase(lo, hi, math.pi):
        rl = -1.0
    return max(rl, -1.0), min(rh, 1.0)


@njit(cache=True)
def isin(lo, hi):
    if not (hi - lo < TWO_PI):
        return -1.0, 1.0
    s1 = math.sin(lo)
    s2 = math.sin(hi)
    rl = dn_lib(min(s1, s2))
    rh = up_lib(max(s1, s2))
    if _contains_phase(lo, hi, 0.5 * math.pi):
        rh = 1.0
    if _contains_phase(lo, hi, -0.5 * math.pi):
        rl = -1.0
    return max(rl, -1.0), min(rh, 1.0)


@njit(cache=True)
def ipow01(xl, xh, rl, rh):
    """``[x]^[r]`` for ``[x] ⊆ [0, 1]`` and ``[r] ⊆ [0, ∞]``.

    ``x^r`` rises with ``x`` and falls with ``r`` there, so the bounds are
    ``xl^rh`` and ``xh^rl``, each evaluated as ``exp(r log x)`` with outward rounding.
    """
    if xl <= 0.0 or not (rh < 1e300):
        lo = 0.0
    else:
        lo = max(0.0, dn_lib(math.exp(dn(rh * dn_lib(math.log(xl))))))
    if rl <= 0.0 or xh >= 1.0:
        hi = 1.0
    elif xh <= 0.0:
        hi = 0.0 if rl > 0.0 else 1.0
    else:
        hi = min(1.0, up_lib(math.exp(up(rl * up_lib(math.log(xh))))))
    return lo, hi
