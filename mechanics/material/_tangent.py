r"""Consistent tangent of the thesis-consistent 3D update, in the eigenbasis of C-bar (numba).

Fourth-order tensors with the minor symmetries are Mandel 6 × 6 matrices here: the symmetric
index pairs in the order 11, 22, 33, 23, 13, 12 with weights 1 or √2, so that a double
contraction is a matrix product. :func:`consistent_tangent` assembles the tangent of the
stress from the fictitious tangent :math:`\mathbb A = 2\,\partial\mathbf A/\partial\bar{\mathbf
C}` that :func:`mechanics.material._kernel._update_point` builds, and transforms it to
:math:`\partial\mathbf P/\partial\mathbf F`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)
# Mandel order of the symmetric index pairs, and the weights 1 or sqrt(2). Tuples, not
# arrays: numba indexes a global tuple in registers, a global array through a reference
# count per access.
MANDEL_I = (0, 1, 2, 1, 0, 0)
MANDEL_J = (0, 1, 2, 2, 2, 1)
MANDEL_WEIGHTS = (1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2)
_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}
# Functions that allocate nothing compile without numba's reference counting (a private
# but long-standing numba option): every array they touch then costs no NRT call.
_NO_NRT = {**_JIT, "_nrt": False}


@njit(**_NO_NRT)
def consistent_tangent(
    F, Q, cv, A, g, M, trA, j23, J, pvol, kappa, omD, dD, phi, isochoric_phi, S_ref, dPdF, w2
):
    r"""dP/dF of the thesis-consistent form from the fictitious tangent M = 2 dA/dC-bar.

    .. math:: \mathbb C = (1 - D)\big[\mathbb C_\mathrm{vol} + J^{-4/3}\mathbb P:\mathbb A:
              \mathbb P^T + \tfrac23 (\mathbf A:\bar{\mathbf C})\tilde{\mathbb P}
              - \tfrac23(\mathbf C^{-1}\otimes\mathbf S_\mathrm{iso}
              + \mathbf S_\mathrm{iso}\otimes\mathbf C^{-1})\big]
              - 2\frac{\partial D}{\partial\phi}\,\mathbf S_0\otimes
              \frac{\partial\phi}{\partial\mathbf C}, \quad
              \frac{\partial|\bar{\mathbf C}|}{\partial\mathbf C} = \frac{J^{-2/3}}{\phi}
              \Big(\bar{\mathbf C} - \frac{\phi^2}{3}\bar{\mathbf C}^{-1}\Big), \quad
              \frac{\partial|\mathbf C|}{\partial\mathbf C} = \frac{\mathbf C}{\phi}

    (all in the Mandel notation of the eigenbasis), then
    :math:`\partial P_{iJ}/\partial F_{kL} = \delta_{ik} S_{JL} + F_{iA} F_{kB}
    \mathbb C_{AJBL}`.
    """
    inv3 = 1.0 / 3.0
    ci, siso, s0, rowc, colc, rvec, cvec, Ct, G, U, V = w2
    # Elementwise part 2 g of the fictitious tangent.
    for I in range(6):
        M[I, I] += 2.0 * g[MANDEL_I[I], MANDEL_J[I]]
    # In the eigenbasis C-bar and its inverse are diagonal: their Mandel vectors have only
    # the first three components, cv and ci.
    for a in range(3):
        ci[a] = 1.0 / cv[a]
    for I in range(6):
        a, b = MANDEL_I[I], MANDEL_J[I]
        value = j23 * A[a, b]
        if I < 3:
            value -= j23 * inv3 * trA * ci[a]
        siso[I] = MANDEL_WEIGHTS[I] * value
        s0[I] = siso[I] + (J * pvol * j23 * ci[a] if I < 3 else 0.0)
    # P : M : P^T = M - 1/3 ci (cc^T M) - 1/3 (M cc) ci^T + 1/9 (cc^T M cc) ci ci^T
    for K in range(6):
        rowc[K] = cv[0] * M[0, K] + cv[1] * M[1, K] + cv[2] * M[2, K]
        colc[K] = M[K, 0] * cv[0] + M[K, 1] * cv[1] + M[K, 2] * cv[2]
    ccMcc = rowc[0] * cv[0] + rowc[1] * cv[1] + rowc[2] * cv[2]
    j43 = j23 * j23
    ptilde = pvol + J * kappa
    # Everything but M and the diagonal terms is a sum of outer products with ci (nonzero in
    # its first three components): omD (ci x r + c x ci) with
    #   r = -1/3 j43 (cc^T M) - 2/3 J^(-2/3) S_iso + h/2 ci,   c likewise with (M cc),
    #   h = j43 (ccMcc/9 - 2/9 tr A + J p~)   [(2/3) tr(A) P-tilde, volumetric J p~ C^-1 x C^-1],
    # plus the diagonal (2/3 tr A - 2 J p) j43 C-bar^-1 (.) C-bar^-1, and the damage term
    # -2 dD/dphi S_0 x dphi/dC (dphi/dC nonzero in its first three components).
    half_h = 0.5 * j43 * (ccMcc / 9.0 - (2.0 / 9.0) * trA + J * ptilde)
    for I in range(6):
        rvec[I] = omD * (-inv3 * j43 * rowc[I] - (2.0 / 3.0) * j23 * siso[I])
        cvec[I] = omD * (-inv3 * j43 * colc[I] - (2.0 / 3.0) * j23 * siso[I])
    for a in range(3):
        rvec[a] += omD * half_h * ci[a]
        cvec[a] += omD * half_h * ci[a]
    diag = omD * j43 * ((2.0 / 3.0) * trA - 2.0 * J * pvol)
    scale = omD * j43
    for I in range(6):
        for K in range(6):
            Ct[I, K] = scale * M[I, K]
    for I in range(3):
        for K in range(6):
            Ct[I, K] += ci[I] * rvec[K]
            Ct[K, I] += cvec[K] * ci[I]
    for I in range(6):
        odot = ci[MANDEL_I[I]] * ci[MANDEL_J[I]]
        Ct[I, I] += diag * odot
    for K in range(3):
        if isochoric_phi:
            dphi = j23 * (cv[K] - phi * phi / 3.0 * ci[K]) / phi
        else:
            dphi = cv[K] / (j23 * phi)  # C / phi, C = J^(2/3) C-bar
        for I in range(6):
            Ct[I, K] -= 2.0 * dD * s0[I] * dphi
    # G = F Q; dP_iJ/dF_kL = delta_ik S_JL + G_ia Q_Jc G_kb Q_Ld T_acbd, with T_acbd =
    # Ct[(ac), (bd)] / (w_ac w_bd) symmetric in (a, c) and in (b, d): two contractions of
    # symmetric 3 x 3 slices, U[(ac), (kL)] = (G T_ac Q^T)_kL, then (G U_kL Q^T)_iJ.
    for i in range(3):
        for a in range(3):
            G[i, a] = F[i, 0] * Q[0, a] + F[i, 1] * Q[1, a] + F[i, 2] * Q[2, a]
    for I in range(6):
        _sandwich(G, Q, Ct[I, 0], Ct[I, 1], Ct[I, 2], Ct[I, 3], Ct[I, 4], Ct[I, 5], U, I)
    for kL in range(9):
        k, L = kL // 3, kL % 3
        _sandwich(G, Q, U[0, kL], U[1, kL], U[2, kL], U[3, kL], U[4, kL], U[5, kL], V, kL)
        for i in range(3):
            for Jx in range(3):
                value = V[kL, 3 * i + Jx]
                if i == k:
                    value += S_ref[Jx, L]
                dPdF[i, Jx, k, L] = value


@njit(inline="always", **_NO_NRT)
def _sandwich(G, Q, m0, m1, m2, m3, m4, m5, out, row):
    """out[row, 3k + L] = (G T Q^T)_kL for the symmetric T with Mandel components m0..m5."""
    r = 1.0 / SQRT2
    t00, t11, t22, t12, t02, t01 = m0, m1, m2, m3 * r, m4 * r, m5 * r
    for k in range(3):
        g0, g1, g2 = G[k, 0], G[k, 1], G[k, 2]
        h0 = g0 * t00 + g1 * t01 + g2 * t02
        h1 = g0 * t01 + g1 * t11 + g2 * t12
        h2 = g0 * t02 + g1 * t12 + g2 * t22
        for L in range(3):
            out[row, 3 * k + L] = h0 * Q[L, 0] + h1 * Q[L, 1] + h2 * Q[L, 2]


@njit(**_JIT)
def tangent_work():
    return (
        np.empty(6),  # ci
        np.empty(6),  # siso
        np.empty(6),  # s0
        np.empty(6),  # rowc
        np.empty(6),  # colc
        np.empty(6),  # rvec
        np.empty(6),  # cvec
        np.empty((6, 6)),  # Ct
        np.empty((3, 3)),  # G
        np.empty((6, 9)),  # U
        np.empty((9, 9)),  # V
    )
