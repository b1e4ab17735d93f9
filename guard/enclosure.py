"""Sound bounds on how far a plant of the parameter box moves the model's acceleration
(docs/design.md §11).

The tube (:mod:`guard.tube`) needs, per joint, bounds that hold at every posture within the
limits and for every plant of the declared box:

* ``R = M_p⁻¹ (M − M_p)``: the share of a commanded acceleration a plant takes back
  (``|R_ij|``, the fields ``P_TR*``);
* ``M_p⁻¹ (b − b_p) sin q2 · (3, 1)``: the Coriolis error per squared speed (``P_TC*``);
* ``M_p⁻¹ (g − g_p)``: the gravity error (``P_TG*``);
* the model's and the plants' ``|M⁻¹|`` entries (``P_TMI*``, ``P_TFM``).

Each is the supremum of an interval expression over a box of postures and parameters,
found by branch and bound: every box is evaluated in outward-rounded interval arithmetic
(:mod:`guard.interval`), a box whose upper bound cannot exceed a value attained (at a corner
of the parameter box, or at some box's centre) by more than the tolerance is settled, the
others are bisected. The answer is the largest upper bound left, so it is an upper bound
whatever the budget; the budget only decides how close to the supremum it gets (with very
wide boxes, ±30 %, or posture ranges of several radians, it runs out far from it: sound,
loose).

The box's coordinates are ``J1 = I1 + m1 lc1²``, ``m2``, ``l1``, ``lc2``, ``I2`` and
``S1 = m1 lc1`` (for gravity): ``J1`` and ``S1`` rise with every parameter, so the box's two
corners bound them, and the inertia matrix is ``e = J1 + m2 l1²``, ``d = I2 + m2 lc2²``,
``b = m2 l1 lc2`` of those, which keeps the correlations that make no plant of the box near
singular (independent bounds on ``a, b, d``, or on ``m2 l1²`` and ``m2 lc2²``, lose them).
``J1`` and ``S1`` taken independently over-approximate the box (they share ``m1`` and
``lc1``): sound, wider for gravity only. docs/design.md §11 has the measurements.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
from numba import njit

from .interval import add, div, dn, icos, isin, mul, scale, sqr, sub, up

__all__ = ["KINDS", "deviation_bounds"]

#: The quantities bounded, in the order of :func:`_evaluate`'s rows.
KINDS = ("R11", "R12", "R21", "R22", "C1", "C2", "G1", "G2",
         "PMI11", "PMI12", "PMI22", "MI11", "MI12", "MI22")
_NK = len(KINDS)
# the box's dimensions: J1 = I1 + m1 lc1², m2, l1, lc2, I2, S1 = m1 lc1, then q2 and q1
# (S1 and q1 only move gravity)
_NP = 6
_ND = _NP + 2
_Q2 = _NP
_Q1 = _NP + 1
# which dimensions each quantity depends on (a bisection only splits those)
_MASS = [1, 1, 1, 1, 1, 0, 1, 0]
_DEPENDS = np.array([_MASS] * 6 + [[1] * 8] * 2 + [_MASS] * 3 + [[0] * 6 + [1, 0]] * 3,
                    dtype=np.int64)


@njit(cache=True, inline="always")
def _isqrt(lo, hi):
    # IEEE sqrt is correctly rounded: one ulp outward covers it
    return max(0.0, dn(math.sqrt(max(lo, 0.0)))), up(math.sqrt(hi))


# An affine form over the box: ``F[0]`` an interval constant, ``F[1 + k]`` the interval
# coefficient of the deviation of physical parameter ``k`` from the box's centre.


@njit(cache=True)
def _aff_eval(F, dl, dh):
    """The range of the affine form ``F`` over deviations ``δ_k ∈ [dl_k, dh_k]``: each
    deviation occurs once, so the range is exact up to rounding."""
    lo, hi = F[0, 0], F[0, 1]
    for k in range(_NP):
        pl, ph = mul(F[k + 1, 0], F[k + 1, 1], dl[k], dh[k])
        lo, hi = add(lo, hi, pl, ph)
    return lo, hi


@njit(cache=True)
def _aff_axpy(out, al, ah, F):
    """``out += [al, ah] · F``."""
    for r in range(_NP + 1):
        pl, ph = mul(al, ah, F[r, 0], F[r, 1])
        out[r, 0], out[r, 1] = add(out[r, 0], out[r, 1], pl, ph)


@njit(cache=True)
def _z_times(Z, cl, ch, Fe, Fd, Fb, dl, dh, res):
    """``res`` ← the ranges of ``Z X`` for the symmetric matrix
    ``X = [[e + d + 2 c b, d + c b], [d + c b, d]]`` of affine forms ``e, d, b``: each entry
    of ``Z X`` is written as one combination of ``e``, ``d`` and ``c b`` so that each
    deviation occurs once per entry."""
    F = np.zeros((_NP + 1, 2))
    for i in range(2):
        z1, z2 = Z[i, 0], Z[i, 1]
        s12l, s12h = add(z1, z1, z2, z2)                 # z1 + z2, exactly enclosed
        t1l, t1h = add(2.0 * z1, 2.0 * z1, z2, z2)       # 2 z1 + z2 (2 z1 is exact)
        # column 1: z1 e + (z1 + z2) d + (2 z1 + z2) c b
        F[:] = 0.0
        _aff_axpy(F, z1, z1, Fe)
        _aff_axpy(F, s12l, s12h, Fd)
        xl, xh = mul(t1l, t1h, cl, ch)
        _aff_axpy(F, xl, xh, Fb)
        res[i, 0, 0], res[i, 0, 1] = _aff_eval(F, dl, dh)
        # column 2: (z1 + z2) d + z1 c b
        F[:] = 0.0
        _aff_axpy(F, s12l, s12h, Fd)
        xl, xh = mul(z1, z1, cl, ch)
        _aff_axpy(F, xl, xh, Fb)
        res[i, 1, 0], res[i, 1, 1] = _aff_eval(F, dl, dh)


@njit(cache=True)
def _lumped(X, c, F):
    """The plant's ``e = J1 + m2 l1²``, ``d = I2 + m2 lc2²``, ``b = m2 l1 lc2``,
    ``G1 = S1 + m2 l1`` and ``G2 = m2 lc2`` as affine forms in the deviations from the
    centre ``c`` (``F[0:5]``): the value at the centre, and the partial derivatives
    enclosed over the box (the mean value theorem). Coefficient rows: 1 + index of
    J1, m2, l1, lc2, I2, S1."""
    J1, m2, l1, lc2, I2, S1 = c[0], c[1], c[2], c[3], c[4], c[5]
    M2l, M2h = X[2], X[3]
    L1l, L1h = X[4], X[5]
    C2l, C2h = X[6], X[7]
    F[:] = 0.0
    # e = J1 + m2 l1²
    ul, uh = sqr(l1, l1)
    ul, uh = mul(m2, m2, ul, uh)
    F[0, 0, 0], F[0, 0, 1] = add(J1, J1, ul, uh)
    F[0, 1, 0] = F[0, 1, 1] = 1.0                          # ∂/∂J1
    F[0, 2, 0], F[0, 2, 1] = sqr(L1l, L1h)                 # ∂/∂m2 = l1²
    tl, th = mul(M2l, M2h, L1l, L1h)
    F[0, 3, 0], F[0, 3, 1] = scale(2.0, tl, th)            # ∂/∂l1 = 2 m2 l1
    # d = I2 + m2 lc2²
    tl, th = sqr(lc2, lc2)
    tl, th = mul(m2, m2, tl, th)
    F[1, 0, 0], F[1, 0, 1] = add(I2, I2, tl, th)
    F[1, 2, 0], F[1, 2, 1] = sqr(C2l, C2h)                 # ∂/∂m2 = lc2²
    tl, th = mul(M2l, M2h, C2l, C2h)
    F[1, 4, 0], F[1, 4, 1] = scale(2.0, tl, th)            # ∂/∂lc2 = 2 m2 lc2
    F[1, 5, 0] = F[1, 5, 1] = 1.0                          # ∂/∂I2
    # b = m2 l1 lc2
    tl, th = mul(m2, m2, l1, l1)
    F[2, 0, 0], F[2, 0, 1] = mul(tl, th, lc2, lc2)
    F[2, 2, 0], F[2, 2, 1] = mul(L1l, L1h, C2l, C2h)       # ∂/∂m2 = l1 lc2
    F[2, 3, 0], F[2, 3, 1] = mul(M2l, M2h, C2l, C2h)       # ∂/∂l1 = m2 lc2
    F[2, 4, 0], F[2, 4, 1] = mul(M2l, M2h, L1l, L1h)       # ∂/∂lc2 = m2 l1
    # G1 = S1 + m2 l1
    ul, uh = mul(m2, m2, l1, l1)
    F[3, 0, 0], F[3, 0, 1] = add(S1, S1, ul, uh)
    F[3, 2, 0], F[3, 2, 1] = L1l, L1h
    F[3, 3, 0], F[3, 3, 1] = M2l, M2h
    F[3, 6, 0] = F[3, 6, 1] = 1.0                          # ∂/∂S1
    # G2 = m2 lc2
    F[4, 0, 0], F[4, 0, 1] = mul(m2, m2, lc2, lc2)
    F[4, 2, 0], F[4, 2, 1] = C2l, C2h
    F[4, 4, 0], F[4, 4, 1] = M2l, M2h


@njit(cache=True)
def _imatmul(A, B, out):
    """Interval 2×2 product ``out = A B`` (``A[i, j] = (lo, hi)``)."""
    for i in range(2):
        for j in range(2):
            pl, ph = mul(A[i, 0, 0], A[i, 0, 1], B[0, j, 0], B[0, j, 1])
            ql, qh = mul(A[i, 1, 0], A[i, 1, 1], B[1, j, 0], B[1, j, 1])
            out[i, j, 0], out[i, j, 1] = add(pl, ph, ql, qh)


@njit(cache=True)
def _forms(X, C):
    """The affine forms of a box: the deviations' bounds ``(dl, dh)``, the plant's lumped
    quantities ``F`` (:func:`_lumped`), the model minus the plant ``G`` (``e``, ``d``, ``b``)
    and ``Z``, the float inverse of the plant at the box's centre."""
    e0l, e0h, b0, d0 = C[0], C[1], C[2], C[3]
    dl = np.empty(_NP)
    dh = np.empty(_NP)
    cen = np.empty(_NP)
    for k in range(_NP):
        cen[k] = 0.5 * (X[2 * k] + X[2 * k + 1])
        # the deviations' bounds, rounded outward
        dl[k] = dn(X[2 * k] - cen[k])
        dh[k] = up(X[2 * k + 1] - cen[k])
    F = np.empty((5, _NP + 1, 2))
    _lumped(X, cen, F)
    G = np.empty((3, _NP + 1, 2))
    for q in range(3):
        for r in range(_NP + 1):
            G[q, r, 0], G[q, r, 1] = -F[q, r, 1], -F[q, r, 0]
    G[0, 0, 0], G[0, 0, 1] = add(e0l, e0h, G[0, 0, 0], G[0, 0, 1])
    G[1, 0, 0], G[1, 0, 1] = add(d0, d0, G[1, 0, 0], G[1, 0, 1])
    G[2, 0, 0], G[2, 0, 1] = add(b0, b0, G[2, 0, 0], G[2, 0, 1])
    # Z: any Z is sound; the inverse at the centre makes the forms tight
    cc = math.cos(0.5 * (X[2 * _Q2] + X[2 * _Q2 + 1]))
    ec = 0.5 * (F[0, 0, 0] + F[0, 0, 1])
    dc = 0.5 * (F[1, 0, 0] + F[1, 0, 1])
    bc = 0.5 * (F[2, 0, 0] + F[2, 0, 1])
    p11 = ec + dc + 2.0 * bc * cc
    p12 = dc + bc * cc
    pdet = p11 * dc - p12 * p12
    Z = np.empty((2, 2))
    Z[0, 0], Z[0, 1], Z[1, 0], Z[1, 1] = dc / pdet, -p12 / pdet, -p12 / pdet, p11 / pdet
    return dl, dh, F, G, Z


@njit(cache=True)
def _correction(W, Em, Y, out):
    """``out = Y − W E Y`` (interval 2×2 matrices): ``(I + E)⁻¹ Y`` with only the small
    correction carrying ``W``'s width."""
    EY = np.empty((2, 2, 2))
    _imatmul(Em, Y, EY)
    WEY = np.empty((2, 2, 2))
    _imatmul(W, EY, WEY)
    for i in range(2):
        for j in range(2):
            out[i, j, 0], out[i, j, 1] = sub(Y[i, j, 0], Y[i, j, 1], WEY[i, j, 0], WEY[i, j, 1])


@njit(cache=True)
def _coriolis(out, Mi_dev, sl, sh):
    """The Coriolis bound function ``|sin q2| (3 |(M_p⁻¹ Δb)_j1| + |(M_p⁻¹ Δb)_j2|)``
    (``M_p⁻¹ (−(2 v1 v2 + v2²), v1²) Δb sin q2`` with ``|…| ≤ (3 V², V²)``), enclosed with
    its lower end too: the search prunes with it. ``Mi_dev``: ``M_p⁻¹ Δb`` per entry."""
    smax = max(abs(sl), abs(sh))
    smin = 0.0 if sl <= 0.0 <= sh else min(abs(sl), abs(sh))
    for j in range(2):
        hi = 0.0
        lo = 0.0
        for k in range(2):
            w = 3.0 if k == 0 else 1.0
            a, b = Mi_dev[j, k, 0], Mi_dev[j, k, 1]
            hi = up(hi + w * max(abs(a), abs(b)))
            lo = dn(lo + w * (0.0 if a <= 0.0 <= b else min(abs(a), abs(b))))
        out[4 + j, 0], out[4 + j, 1] = max(dn(lo * smin), 0.0), up(hi * smax)


@njit(cache=True)
def _gravity(X, C, F, Z, W, Em, dl, dh, out):
    """``M_p⁻¹ g (ΔG1 cos q1 + ΔG2 cos(q1 + q2), ΔG2 cos(q1 + q2))`` as ``W Z Δg``, with
    ``Z Δg``'s rows as ``g (z1 cos q1 ΔG1 + (z1 + z2) cos(q1 + q2) ΔG2)``, ``ΔG`` the model's
    gravity coefficients minus the plant's (affine forms)."""
    g = C[4]
    c1l, c1h = icos(X[2 * _Q1], X[2 * _Q1 + 1])
    ul, uh = add(X[2 * _Q1], X[2 * _Q1 + 1], X[2 * _Q2], X[2 * _Q2 + 1])
    c12l, c12h = icos(ul, uh)
    H1 = np.empty((_NP + 1, 2))
    H2 = np.empty((_NP + 1, 2))
    for r in range(_NP + 1):
        H1[r, 0], H1[r, 1] = -F[3, r, 1], -F[3, r, 0]
        H2[r, 0], H2[r, 1] = -F[4, r, 1], -F[4, r, 0]
    H1[0, 0], H1[0, 1] = add(C[5], C[6], H1[0, 0], H1[0, 1])
    H2[0, 0], H2[0, 1] = add(C[7], C[8], H2[0, 0], H2[0, 1])
    zg = np.empty((2, 1, 2))
    A = np.empty((_NP + 1, 2))
    for i in range(2):
        z1, z2 = Z[i, 0], Z[i, 1]
        s12l, s12h = add(z1, z1, z2, z2)
        A[:] = 0.0
        pl, ph = scale(z1, c1l, c1h)
        _aff_axpy(A, pl, ph, H1)
        pl, ph = mul(s12l, s12h, c12l, c12h)
        _aff_axpy(A, pl, ph, H2)
        pl, ph = _aff_eval(A, dl, dh)
        zg[i, 0, 0], zg[i, 0, 1] = scale(g, pl, ph)
    # a 2×1 column: pad to 2×2 for the shared product
    Y = np.zeros((2, 2, 2))
    Y[:, 0, :] = zg[:, 0, :]
    res = np.empty((2, 2, 2))
    _correction(W, Em, Y, res)
    out[6, 0], out[6, 1] = res[0, 0, 0], res[0, 0, 1]
    out[7, 0], out[7, 1] = res[1, 0, 0], res[1, 0, 1]


@njit(cache=True)
def _inverse_parts(ZM):
    """``(ok, W, E)`` from ``Z M_p = I + E``: ``W = (I + E)⁻¹ = adj / det`` (``ok`` False
    when the determinant's enclosure reaches zero) and ``E``, rounded outward."""
    W = np.empty((2, 2, 2))
    Em = np.empty((2, 2, 2))
    al, ah = mul(ZM[0, 0, 0], ZM[0, 0, 1], ZM[1, 1, 0], ZM[1, 1, 1])
    bl, bh = mul(ZM[0, 1, 0], ZM[0, 1, 1], ZM[1, 0, 0], ZM[1, 0, 1])
    wdl, wdh = sub(al, ah, bl, bh)
    if not wdl > 0.0:
        return False, W, Em
    W[0, 0, 0], W[0, 0, 1] = div(ZM[1, 1, 0], ZM[1, 1, 1], wdl, wdh)
    W[1, 1, 0], W[1, 1, 1] = div(ZM[0, 0, 0], ZM[0, 0, 1], wdl, wdh)
    W[0, 1, 0], W[0, 1, 1] = div(-ZM[0, 1, 1], -ZM[0, 1, 0], wdl, wdh)
    W[1, 0, 0], W[1, 0, 1] = div(-ZM[1, 0, 1], -ZM[1, 0, 0], wdl, wdh)
    for i in range(2):
        for j in range(2):
            one = 1.0 if i == j else 0.0
            Em[i, j, 0] = dn(ZM[i, j, 0] - one)
            Em[i, j, 1] = up(ZM[i, j, 1] - one)
    return True, W, Em


@njit(cache=True)
def _plant_inverse(X, G, Z, W, Em, dl, dh, out):
    """The plant's ``M_p⁻¹`` entries (``out[8:11]``) and the Coriolis bounds (``out[4:6]``)."""
    # M_p⁻¹ = (I + E)⁻¹ Z (its enclosure as Z − W E Z needed ~10× fewer boxes than W Z)
    Zi = np.empty((2, 2, 2))
    for i in range(2):
        for j in range(2):
            Zi[i, j, 0] = Zi[i, j, 1] = Z[i, j]
    Mi = np.empty((2, 2, 2))
    _correction(W, Em, Zi, Mi)
    out[8, 0], out[8, 1] = Mi[0, 0, 0], Mi[0, 0, 1]
    # M_p⁻¹ is symmetric: its (1, 2) entry lies in both enclosures
    out[9, 0] = max(Mi[0, 1, 0], Mi[1, 0, 0])
    out[9, 1] = min(Mi[0, 1, 1], Mi[1, 0, 1])
    out[10, 0], out[10, 1] = Mi[1, 1, 0], Mi[1, 1, 1]
    # M_p⁻¹ Δb = (I + E)⁻¹ (Z Δb): a point times an affine form, then the correction
    dbl, dbh = _aff_eval(G[2], dl, dh)
    ZB = np.empty((2, 2, 2))
    for i in range(2):
        for j in range(2):
            ZB[i, j, 0], ZB[i, j, 1] = scale(Z[i, j], dbl, dbh)
    MB = np.empty((2, 2, 2))
    _correction(W, Em, ZB, MB)
    sl, sh = isin(X[2 * _Q2], X[2 * _Q2 + 1])
    _coriolis(out, MB, sl, sh)


@njit(cache=True)
def _evaluate(X, C, out, want):
    """Enclosures of the quantities of :data:`KINDS` over the box ``X`` (``X[2k], X[2k+1]``
    the bounds of dimension ``k``), written to ``out[k, 0:2]``: all of them when
    ``want < 0``, else at least quantity ``want`` (the others a search does not need are
    skipped).

    ``C``: the model's ``e0 = a − d`` (an interval, ``C[0:2]``: the subtraction rounds),
    ``b0``, ``d0``, ``g``, and the model's gravity coefficients over ``g``,
    ``m1 lc1 + m2 l1`` and ``m2 lc2`` (intervals, ``C[5:7]`` and ``C[7:9]``).

    A centred form (Krawczyk's idea): with ``Z`` any matrix (the inverse of the plant at the
    box's centre, in floats), ``Z M_p = I + E`` and ``M_p⁻¹ = (I + E)⁻¹ Z``, so
    ``R = M_p⁻¹ (M − M_p) = (I + E)⁻¹ Z (M − M_p)``. ``E`` and ``Z (M − M_p)`` are affine in
    the deviations of the box's parameters from its centre (:func:`_lumped`: products by the
    mean value theorem, their slopes enclosed over the box), each deviation occurring once,
    so their ranges are tight; ``(I + E)⁻¹`` is near the identity, and the products with it
    are written as ``X − W E X`` so that only a small correction carries its width. The
    error then shrinks like the square of the box's width, where a direct evaluation of
    ``adj(M_p) (M − M_p) / det M_p`` shrinks only like the width (and needed 10⁵ boxes to
    come within 40 % of the supremum).
    """
    e0l, e0h, b0, d0 = C[0], C[1], C[2], C[3]
    every = want < 0
    if every or want >= _NK - 3:
        _model_inverse(e0l, e0h, b0, d0, X, out)
        if not every:
            return
    cl, ch = icos(X[2 * _Q2], X[2 * _Q2 + 1])
    dl, dh, F, G, Z = _forms(X, C)
    ZM = np.empty((2, 2, 2))
    _z_times(Z, cl, ch, F[0], F[1], F[2], dl, dh, ZM)          # Z M_p = I + E
    ok, W, Em = _inverse_parts(ZM)
    if not ok:
        for k in range(_NK - 3):
            out[k, 0] = -np.inf
            out[k, 1] = np.inf
        return
    if every or want < 4:
        # R = (I + E)⁻¹ Z (M − M_p)
        ZD = np.empty((2, 2, 2))
        _z_times(Z, cl, ch, G[0], G[1], G[2], dl, dh, ZD)
        Rm = np.empty((2, 2, 2))
        _correction(W, Em, ZD, Rm)
        for i in range(2):
            for j in range(2):
                out[2 * i + j, 0], out[2 * i + j, 1] = Rm[i, j, 0], Rm[i, j, 1]
    if every or 4 <= want <= 5 or 8 <= want <= 10:
        _plant_inverse(X, G, Z, W, Em, dl, dh, out)
    if every or want in (6, 7):
        _gravity(X, C, F, Z, W, Em, dl, dh, out)


@njit(cache=True)
def _model_inverse(e0l, e0h, b0, d0, X, out):
    """The model's own ``M⁻¹`` entries over the box's postures (``out[-3:]``)."""
    cl, ch = icos(X[2 * _Q2], X[2 * _Q2 + 1])
    # det = e0 d0 − b0² cos² q2
    c2l, c2h = sqr(cl, ch)
    pl, ph = mul(e0l, e0h, d0, d0)
    ql, qh = mul(b0, b0, b0, b0)
    ql, qh = mul(ql, qh, c2l, c2h)
    mdl, mdh = sub(pl, ph, ql, qh)
    if mdl <= 0.0:
        for k in range(_NK - 3, _NK):
            out[k, 0] = -np.inf
            out[k, 1] = np.inf
    else:
        mbl, mbh = scale(b0, cl, ch)
        out[11, 0], out[11, 1] = div(d0, d0, mdl, mdh)
        pl, ph = sub(-d0, -d0, mbl, mbh)
        out[12, 0], out[12, 1] = div(pl, ph, mdl, mdh)
        pl, ph = add(e0l, e0h, d0, d0)
        ql, qh = scale(2.0, mbl, mbh)
        pl, ph = add(pl, ph, ql, qh)
        out[13, 0], out[13, 1] = div(pl, ph, mdl, mdh)


@njit(cache=True)
def _evaluate_all(boxes, C, k, hi, lo):
    """For each box (rows of ``boxes``): ``hi`` an upper bound of ``|quantity k|`` over it,
    ``lo`` a lower bound of ``|quantity k|`` at its centre."""
    out = np.empty((_NK, 2))
    mid = np.empty(2 * _ND)
    for n in range(boxes.shape[0]):
        _evaluate(boxes[n], C, out, k)
        hi[n] = max(abs(out[k, 0]), abs(out[k, 1]))
        if not hi[n] <= np.inf:
            # a NaN (only from an overflow) bounds nothing: count it as unbounded
            hi[n] = np.inf
        for j in range(_ND):
            m = 0.5 * (boxes[n, 2 * j] + boxes[n, 2 * j + 1])
            mid[2 * j] = m
            mid[2 * j + 1] = m
        _evaluate(mid, C, out, k)
        a, b = out[k, 0], out[k, 1]
        lo[n] = 0.0 if (a <= 0.0 <= b or not (a == a and b == b)) else min(abs(a), abs(b))


def _incumbent(box0, C, k, dims) -> float:
    """The largest value of ``|quantity k|`` found at the parameter box's corners (of the
    dimensions it depends on) on a grid of postures: a lower bound of the supremum."""
    pdims = [j for j in dims if j < _NP]
    grids = [np.linspace(box0[2 * j], box0[2 * j + 1], 129 if j == _Q2 else 9)
             for j in dims if j >= _NP]
    pts = []
    for corner in itertools.product((0, 1), repeat=len(pdims)):
        for post in itertools.product(*grids):
            x = box0.copy()
            for j, c in zip(pdims, corner):
                x[2 * j] = x[2 * j + 1] = box0[2 * j + c]
            for j, v in zip([j for j in dims if j >= _NP], post):
                x[2 * j] = x[2 * j + 1] = v
            for j in range(_ND):
                if j not in dims:
                    x[2 * j] = x[2 * j + 1] = 0.5 * (box0[2 * j] + box0[2 * j + 1])
            pts.append(x)
    pts = np.array(pts)
    hi = np.empty(len(pts))
    lo = np.empty(len(pts))
    _evaluate_all(pts, C, k, hi, lo)
    return float(lo.max())


def _supremum(box0: np.ndarray, C: np.ndarray, k: int, tol: float, budget: int) -> float:
    """Upper bound of ``sup |quantity k|`` over ``box0``: within ``tol`` (relative) of the
    supremum, unless ``budget`` box evaluations run out first (then looser, still an upper
    bound). ``best``, the largest value found at a point (a corner of the parameter box on a
    grid of postures, or a box's centre), is a lower bound of the supremum; every box whose
    upper bound exceeds ``best (1 + tol) +`` :data:`ABS_TOL` is bisected."""
    dims = [j for j in range(_ND) if _DEPENDS[k, j] and box0[2 * j + 1] > box0[2 * j]]
    # widths a split is judged against: a parameter's whole range, but a posture's
    # POSTURE_SCALE radians (the quantities turn with sin and cos of the posture, and a
    # posture cell as wide as the range's 1/32 still moves sin q2 by ~25 %)
    width0 = np.array([box0[2 * j + 1] - box0[2 * j] for j in range(_ND)])
    width0[_Q2] = width0[_Q1] = POSTURE_SCALE
    # start from cells along q2 (the posture moves every quantity most)
    n0 = 32 if _Q2 in dims else 1
    edges = np.linspace(box0[2 * _Q2], box0[2 * _Q2 + 1], n0 + 1)
    boxes = np.repeat(box0[None, :], n0, axis=0)
    boxes[:, 2 * _Q2], boxes[:, 2 * _Q2 + 1] = edges[:-1], edges[1:]
    if n0 > 1:
        boxes[-1, 2 * _Q2 + 1] = box0[2 * _Q2 + 1]
    hi = np.empty(n0)
    lo = np.empty(n0)
    _evaluate_all(boxes, C, k, hi, lo)
    # a good incumbent first: the value at every corner of the parameter box on a grid of
    # postures (the suprema sit at or near such corners), so that the search below only
    # has to prove that nothing exceeds it by more than tol
    best = max(float(lo.max()), _incumbent(box0, C, k, dims))
    used = n0
    settled = 0.0     # the largest upper bound of the boxes no longer split
    while True:
        # a box that cannot exceed a value attained is dropped; one within tol of it is
        # kept (its bound counts) but not split further
        close = hi <= best * (1.0 + tol) + ABS_TOL
        settled = max(settled, float(hi[close & (hi > best)].max(initial=0.0)))
        boxes, hi = boxes[~close], hi[~close]
        if boxes.shape[0] == 0 or used >= budget or not dims:
            break
        # bisect every box left along its widest dimension (relative to the start)
        rel = np.stack([(boxes[:, 2 * j + 1] - boxes[:, 2 * j]) / width0[j] for j in dims], axis=1)
        split = np.asarray(dims)[np.argmax(rel, axis=1)]
        rows = np.arange(boxes.shape[0])
        mid = 0.5 * (boxes[rows, 2 * split] + boxes[rows, 2 * split + 1])
        left = boxes.copy()
        right = boxes.copy()
        left[rows, 2 * split + 1] = mid
        right[rows, 2 * split] = mid
        boxes = np.concatenate([left, right])
        hi = np.empty(boxes.shape[0])
        lo = np.empty(boxes.shape[0])
        _evaluate_all(boxes, C, k, hi, lo)
        used += boxes.shape[0]
        best = max(best, float(lo.max()))
    return max(best, settled, float(hi.max(initial=0.0)))


#: Absolute slack of :func:`_supremum`'s stopping test: a quantity that is zero (a deviation
#: with no parameter declared, noise only) is bounded by its rounding, ~1e-14, at once. A
#: relative test alone never met it: each such search spent its whole budget, 16 cells ×
#: 6 zero quantities at ~0.07 s, ~7 s of a noise-only build.
ABS_TOL = 1e-12

#: The width [rad] of a posture interval that counts as much as a parameter's whole range
#: when the search picks which dimension of a box to bisect (:func:`_supremum`).
POSTURE_SCALE = 0.25


def deviation_bounds(model, lo, hi, q_min, q_max, tol: float = 0.01,
                     budget: int = 40_000) -> dict:
    """Sound bounds of every quantity of :data:`KINDS` over postures ``q_min ≤ q ≤ q_max``
    [rad] and every plant whose parameters lie between the :class:`guard.params.ArmParams`
    ``lo`` and ``hi`` (the model ``model`` among them).

    Returns
    -------
    dict
        ``{kind: bound}``; ``R*`` dimensionless, ``C*`` [rad/s² per (rad/s)²], ``G*``
        [rad/s²], ``PMI*``, ``MI*`` [1/(kg·m²)].
    """
    a0, b0, d0, g10, g20 = model.model_vector()
    # J1 = I1 + m1 lc1² and S1 = m1 lc1 are increasing in every parameter: the box's corners
    # bound them (three roundings each, inside the 2⁻⁴⁸ widening); the rest are the box's own
    J1 = (dn(lo.I1 + lo.m1 * lo.lc1 ** 2) * (1 - 2.0 ** -48), up(hi.I1 + hi.m1 * hi.lc1 ** 2) * (1 + 2.0 ** -48))
    S1 = (lo.m1 * lo.lc1 * (1 - 2.0 ** -48), hi.m1 * hi.lc1 * (1 + 2.0 ** -48))
    box = np.array([*J1, lo.m2, hi.m2, lo.l1, hi.l1, lo.lc2, hi.lc2, lo.I2, hi.I2, *S1,
                    q_min[1], q_max[1], q_min[0], q_max[0]], dtype=float)
    g = model.g
    G10, G20 = (g10 / g, g20 / g) if g > 0 else (0.0, 0.0)
    # the kernels' model is the floats a0, b0, d0, g10, g20 themselves: a0 − d0 and the
    # divisions by g round, so they enter as intervals one ulp wide each way
    C = np.array([dn(a0 - d0), up(a0 - d0), b0, d0, g, dn(G10), up(G10), dn(G20), up(G20)])
    out = {}
    for k, name in enumerate(KINDS):
        if name in ("G1", "G2") and g == 0.0:
            out[name] = 0.0
            continue
        out[name] = _supremum(box, C, k, tol, budget)
    return out
