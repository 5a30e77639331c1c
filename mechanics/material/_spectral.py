r"""Ogden stresses as isotropic matrix functions, with robust divided differences (numba).

In terms of the isochoric right Cauchy–Green tensor :math:`\bar{\mathbf C}`, an Ogden
energy :math:`\Psi = \sum_i \frac{\mu_i}{\alpha_i}(\operatorname{tr}\bar{\mathbf C}^{\alpha_i/2}
- 3)` (Eqs 5.10, 5.21) has the fictitious stress

.. math:: \hat{\mathbf S} = 2\frac{\partial\Psi}{\partial\bar{\mathbf C}}
          = f(\bar{\mathbf C}), \qquad f(c) = \sum_i \mu_i c^{\beta_i},
          \quad \beta_i = \alpha_i/2 - 1,

a matrix function: :math:`f(\bar{\mathbf C}) = \sum_a f(c_a)\, \mathbf N_a\otimes\mathbf N_a`
for the eigenpairs :math:`(c_a, \mathbf N_a) = (\bar\lambda_a^2, \mathbf N_a)`. Its first and
second derivatives follow from the Daleckii–Krein formulas: in the eigenbasis,

.. math:: \mathrm Df[\mathbf X]_{ab} = f^{[1]}(c_a, c_b)\, X_{ab}, \qquad
          \mathrm D^2 f[\mathbf Y, \mathbf X]_{ab} = \sum_k f^{[2]}(c_a, c_k, c_b)
          (Y_{ak} X_{kb} + X_{ak} Y_{kb}),

with the divided differences :math:`f^{[1]}(a, b) = (f(a) - f(b))/(a - b)` and
:math:`f^{[2]}(a, b, c) = (f^{[1]}(b, c) - f^{[1]}(a, b))/(c - a)`. At equal eigenvalues
(the identity, any uniaxial state) these are limits, :math:`f^{[1]}(a, a) = f'(a)`,
:math:`f^{[2]}(a, a, a) = f''(a)/2`; they are evaluated here by Taylor series about the
midpoint (mean) of nearly equal arguments, and by the quotients elsewhere, so that they are
accurate to round-off for any spread of the eigenvalues.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}
# Functions that allocate nothing compile without numba's reference counting (a private
# but long-standing numba option): every array they touch then costs no NRT call.
_NO_NRT = {**_JIT, "_nrt": False}

# Relative spread below which the quotients lose more digits than the Taylor series'
# truncation error (about spread^8 for f1, spread^7 for f2).
_F1_TAYLOR = 1e-2
_F2_TAYLOR = 2e-2
_JACOBI_SWEEPS = 50
# Smaller eigenvalue gap, relative to the spread, from which eigh3 starts from the closed
# form (the roots' error grows as eps/gap).
_CLOSED_FORM_GAP = 1e-3
# Smallest spread of the eigenvalues, relative to their mean, for the closed form.
_CLOSED_FORM_SPREAD = 1e-5


@njit(**_NO_NRT)
def _quadratic(A, Q, i, j):
    """(Q^T A Q)_ij."""
    acc = 0.0
    for k in range(3):
        acc += Q[k, i] * (A[k, 0] * Q[0, j] + A[k, 1] * Q[1, j] + A[k, 2] * Q[2, j])
    return acc


@njit(**_NO_NRT)
def _null_vector(A, lam, Q, col):
    """Unit vector of the null space of A - lam I (simple eigenvalue) into Q[:, col], from
    the largest cross product of two of its rows; False if they are all zero."""
    r00, r01, r02 = A[0, 0] - lam, A[0, 1], A[0, 2]
    r11, r12, r22 = A[1, 1] - lam, A[1, 2], A[2, 2] - lam
    best = 0.0
    x = y = z = 0.0
    # rows 0 x 1, 0 x 2, 1 x 2 of the symmetric matrix
    for u0, u1, u2, v0, v1, v2 in (
        (r00, r01, r02, r01, r11, r12),
        (r00, r01, r02, r02, r12, r22),
        (r01, r11, r12, r02, r12, r22),
    ):
        c0 = u1 * v2 - u2 * v1
        c1 = u2 * v0 - u0 * v2
        c2 = u0 * v1 - u1 * v0
        norm = c0 * c0 + c1 * c1 + c2 * c2
        if norm > best:
            best, x, y, z = norm, c0, c1, c2
    if not best > 0.0:
        return False
    inv = 1.0 / math.sqrt(best)
    Q[0, col], Q[1, col], Q[2, col] = x * inv, y * inv, z * inv
    return True


@njit(**_NO_NRT)
def _closed_form(A, Q):
    """Eigenvectors of a symmetric 3 x 3 matrix with well separated eigenvalues, in
    ascending order of the eigenvalues, into the columns of Q; False where they are not
    well separated (Q is then undefined)."""
    m = (A[0, 0] + A[1, 1] + A[2, 2]) / 3.0
    b00, b11, b22 = A[0, 0] - m, A[1, 1] - m, A[2, 2] - m
    a01, a02, a12 = A[0, 1], A[0, 2], A[1, 2]
    p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
    # A deviatoric part near round-off of the mean (C-bar near I) is left to Jacobi.
    if not p2 > (_CLOSED_FORM_SPREAD * m) ** 2:
        return False
    p = math.sqrt(p2)
    det = (
        b00 * (b11 * b22 - a12 * a12)
        - a01 * (a01 * b22 - a12 * a02)
        + a02 * (a01 * a12 - b11 * a02)
    )
    r = min(1.0, max(-1.0, det / (2.0 * p2 * p)))
    phi = math.acos(r) / 3.0
    hi = m + 2.0 * p * math.cos(phi)
    lo = m + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    mid = 3.0 * m - lo - hi
    if min(mid - lo, hi - mid) < _CLOSED_FORM_GAP * (hi - lo):
        return False
    if not (_null_vector(A, lo, Q, 0) and _null_vector(A, hi, Q, 2)):
        return False
    # Orthonormal basis: the third column made orthogonal to the first, the second their
    # cross product.
    d = Q[0, 0] * Q[0, 2] + Q[1, 0] * Q[1, 2] + Q[2, 0] * Q[2, 2]
    x, y, z = Q[0, 2] - d * Q[0, 0], Q[1, 2] - d * Q[1, 0], Q[2, 2] - d * Q[2, 0]
    norm = x * x + y * y + z * z
    if not norm > 0.5:
        return False
    inv = 1.0 / math.sqrt(norm)
    Q[0, 2], Q[1, 2], Q[2, 2] = x * inv, y * inv, z * inv
    Q[0, 1] = Q[1, 2] * Q[2, 0] - Q[2, 2] * Q[1, 0]
    Q[1, 1] = Q[2, 2] * Q[0, 0] - Q[0, 2] * Q[2, 0]
    Q[2, 1] = Q[0, 2] * Q[1, 0] - Q[1, 2] * Q[0, 0]
    return True


@njit(**_NO_NRT)
def eigh3(A, w, Q):
    r"""Eigen-decomposition of a symmetric 3 × 3 matrix: closed form, polished by Jacobi.

    Where the eigenvalues are well apart (the smaller gap at least ``_CLOSED_FORM_GAP`` of
    their spread), the trigonometric roots of the characteristic cubic and cross products
    of the rows of :math:`\mathbf A - \lambda\mathbf I` give a nearly diagonalising
    orthonormal basis, and cyclic Jacobi rotations from there converge in one sweep. Where
    they are not, the roots lose accuracy and the cross products their orthogonality, and
    Jacobi starts from the identity: it is accurate for (nearly) equal eigenvalues.

    Parameters
    ----------
    A : (3, 3) float64 ndarray
        Symmetric matrix (not modified).
    w : (3,) float64 ndarray
        Receives the eigenvalues in ascending order.
    Q : (3, 3) float64 ndarray
        Receives the orthonormal eigenvectors as columns: ``A = Q diag(w) Q^T``.
    """
    if _closed_form(A, Q):
        a00, a11, a22 = _quadratic(A, Q, 0, 0), _quadratic(A, Q, 1, 1), _quadratic(A, Q, 2, 2)
        a01, a02, a12 = _quadratic(A, Q, 0, 1), _quadratic(A, Q, 0, 2), _quadratic(A, Q, 1, 2)
    else:
        a00, a11, a22 = A[0, 0], A[1, 1], A[2, 2]
        a01, a02, a12 = A[0, 1], A[0, 2], A[1, 2]
        for i in range(3):
            for j in range(3):
                Q[i, j] = 1.0 if i == j else 0.0
    scale = abs(a00) + abs(a11) + abs(a22) + 1e-300
    for _ in range(_JACOBI_SWEEPS):
        off = abs(a01) + abs(a02) + abs(a12)
        if off <= 1e-17 * scale:
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            if p == 0 and q == 1:
                apq, app, aqq = a01, a00, a11
            elif p == 0:
                apq, app, aqq = a02, a00, a22
            else:
                apq, app, aqq = a12, a11, a22
            if apq == 0.0:
                continue
            theta = (aqq - app) / (2.0 * apq)
            t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
            cs = 1.0 / math.sqrt(t * t + 1.0)
            sn = t * cs
            # Rotate rows/columns p, q of the symmetric matrix (r is the third index).
            if p == 0 and q == 1:
                a00, a11 = app - t * apq, aqq + t * apq
                a01 = 0.0
                a02, a12 = cs * a02 - sn * a12, sn * a02 + cs * a12
            elif p == 0:
                a00, a22 = app - t * apq, aqq + t * apq
                a02 = 0.0
                a01, a12 = cs * a01 - sn * a12, sn * a01 + cs * a12
            else:
                a11, a22 = app - t * apq, aqq + t * apq
                a12 = 0.0
                a01, a02 = cs * a01 - sn * a02, sn * a01 + cs * a02
            for k in range(3):
                qp, qq = Q[k, p], Q[k, q]
                Q[k, p] = cs * qp - sn * qq
                Q[k, q] = sn * qp + cs * qq
    w[0], w[1], w[2] = a00, a11, a22
    # Ascending order (a column swap of Q per exchange).
    for i in range(2):
        for j in range(2 - i):
            if w[j] > w[j + 1]:
                w[j], w[j + 1] = w[j + 1], w[j]
                for k in range(3):
                    Q[k, j], Q[k, j + 1] = Q[k, j + 1], Q[k, j]


@njit(**_NO_NRT)
def _derivatives(x, mu, beta, row, n, out):
    """f^(k)(x) for k = 0..n of f(c) = sum_i mu_i c^beta_i (row ``row`` of mu, beta), into
    out[0..n]."""
    for k in range(n + 1):
        out[k] = 0.0
    lx = math.log(x)
    for i in range(mu.shape[1]):
        term = mu[row, i] * math.exp(beta[row, i] * lx)
        for k in range(n + 1):
            out[k] += term
            term *= (beta[row, i] - k) / x


@njit(**_NO_NRT)
def _first_taylor(ca, cb, mu, beta, row, work):
    """f[ca, cb] for nearly equal arguments (the quotient is inline in matrix_function)."""
    # f[a, b] = sum over odd k of f^(k)(m) d^(k-1) / k!, d = (a - b)/2.
    m = 0.5 * (ca + cb)
    d2 = (0.5 * (ca - cb)) ** 2
    _derivatives(m, mu, beta, row, 7, work)
    return work[1] + d2 * (work[3] / 6.0 + d2 * (work[5] / 120.0 + d2 * work[7] / 5040.0))


@njit(**_NO_NRT)
def _second_taylor(lo, mid, hi, mu, beta, row, work):
    """f[lo, mid, hi] for lo <= mid <= hi nearly equal (the quotient is inline in
    matrix_function)."""
    # f[x0, x1, x2] = sum_n f^(n)(m)/n! h_(n-2)(delta), h_k the complete homogeneous
    # symmetric polynomials of the deviations from the mean (power sums, p_1 = h_1 = 0).
    m = (lo + mid + hi) / 3.0
    d0, d1, d2 = lo - m, mid - m, hi - m
    p2 = d0 * d0 + d1 * d1 + d2 * d2
    p3 = d0**3 + d1**3 + d2**3
    p4 = d0**4 + d1**4 + d2**4
    p5 = d0**5 + d1**5 + d2**5
    h2 = p2 / 2.0
    h3 = p3 / 3.0
    h4 = (p2 * h2 + p4) / 4.0
    h5 = (p2 * h3 + p3 * h2 + p5) / 5.0
    _derivatives(m, mu, beta, row, 7, work)
    return (
        work[2] / 2.0
        + work[4] / 24.0 * h2
        + work[5] / 120.0 * h3
        + work[6] / 720.0 * h4
        + work[7] / 5040.0 * h5
    )


@njit(inline="always", **_NO_NRT)
def matrix_function(c, logc, mu, beta, row, second, f, f1, f2, taylor, half_f2):
    r"""Values and divided differences of :math:`f(c) = \sum_i \mu_i c^{\beta_i}`.

    Parameters
    ----------
    c, logc : (3,) float64 ndarray
        Eigenvalues :math:`c_1 \le c_2 \le c_3` (ascending, > 0) and their logarithms.
    mu, beta : (R, P) float64 ndarray
        :math:`\mu_i` and :math:`\beta_i = \alpha_i/2 - 1`, one function per row.
    row : int
        The row of ``mu`` and ``beta`` to use (a row index, not a view: a view costs a
        reference count per call in numba).
    second : bool
        Also fill ``f2`` (needed by the tangent only).
    f : (3,) float64 ndarray
        Receives :math:`f(c_a)`.
    f1 : (3, 3) float64 ndarray
        Receives :math:`f^{[1]}(c_a, c_b)` (symmetric; :math:`f'(c_a)` on the diagonal).
    f2 : (3, 3, 3) float64 ndarray
        Receives :math:`f^{[2]}(c_a, c_k, c_b)`, symmetric in its three indices.
    taylor, half_f2 : (8,), (3,) float64 ndarray
        Scratch.
    """
    for a in range(3):
        value = 0.0
        slope = 0.0
        curve = 0.0
        for i in range(mu.shape[1]):
            b = beta[row, i]
            term = mu[row, i] * math.exp(b * logc[a])
            value += term
            slope += b * term
            curve += b * (b - 1.0) * term
        f[a] = value
        f1[a, a] = slope / c[a]
        half_f2[a] = 0.5 * curve / (c[a] * c[a])
    # The quotients inline; the Taylor series (rare) in a call.
    for a, b in ((0, 1), (0, 2), (1, 2)):
        ca, cb = c[a], c[b]
        if abs(ca - cb) > _F1_TAYLOR * max(ca, cb):
            value = (f[a] - f[b]) / (ca - cb)
        else:
            value = _first_taylor(ca, cb, mu, beta, row, taylor)
        f1[a, b] = value
        f1[b, a] = value
    if not second:
        return
    # The ten index triples a <= k <= b; the ascending order makes c_a, c_b the extremes.
    for a in range(3):
        for k in range(a, 3):
            for b in range(k, 3):
                lo, hi = c[a], c[b]
                if hi - lo > _F2_TAYLOR * hi:
                    value = (f1[k, b] - f1[a, k]) / (hi - lo)
                elif hi == lo:
                    value = half_f2[a]  # f''/2 (all three equal)
                else:
                    value = _second_taylor(lo, c[k], hi, mu, beta, row, taylor)
                f2[a, k, b] = value
                f2[a, b, k] = value
                f2[k, a, b] = value
                f2[k, b, a] = value
                f2[b, a, k] = value
                f2[b, k, a] = value


def exponents(alpha) -> np.ndarray:
    r""":math:`\beta_i = \alpha_i/2 - 1` of the fictitious Ogden stress :math:`\sum_i\mu_i
    c^{\beta_i}`."""
    return np.asarray(alpha, dtype=np.float64) / 2.0 - 1.0
