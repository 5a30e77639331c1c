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
# Mandel order of the symmetric index pairs, and the weights 1 or sqrt(2).
MANDEL_I = np.array([0, 1, 2, 1, 0, 0])
MANDEL_J = np.array([0, 1, 2, 2, 2, 1])
MANDEL_WEIGHTS = np.array([1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2])
_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}


@njit(**_JIT)
def consistent_tangent(
    F, Q, cv, A, g, M, T, trA, j23, J, pvol, kappa, omD, dD, phi, isochoric_phi, S_ref, dPdF, w2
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
    # Elementwise part 2 g of the fictitious tangent.
    for I in range(6):
        M[I, I] += 2.0 * g[MANDEL_I[I], MANDEL_J[I]]
    ci, cc, siso, s0, rowc, colc, Ct, G, T1, T2 = w2
    # Eigenbasis vectors (Mandel; C-bar and its inverse are diagonal there).
    for I in range(6):
        ci[I] = 0.0
        cc[I] = 0.0
        rowc[I] = 0.0
        colc[I] = 0.0
    for a in range(3):
        ci[a] = 1.0 / cv[a]
        cc[a] = cv[a]
    for I in range(6):
        a, b = MANDEL_I[I], MANDEL_J[I]
        value = j23 * A[a, b]
        if a == b:
            value -= j23 * inv3 * trA / cv[a]
        siso[I] = MANDEL_WEIGHTS[I] * value
        s0[I] = siso[I] + (J * pvol * j23 / cv[a] if a == b else 0.0)
    # P : M : P^T = M - 1/3 ci (cc^T M) - 1/3 (M cc) ci^T + 1/9 (cc^T M cc) ci ci^T
    for K in range(6):
        for I in range(6):
            rowc[K] += cc[I] * M[I, K]
            colc[K] += M[K, I] * cc[I]
    ccMcc = 0.0
    for I in range(6):
        ccMcc += rowc[I] * cc[I]
    j43 = j23 * j23
    Cinv_scale = j23  # C^-1 = J^(-2/3) C-bar^-1
    ptilde = pvol + J * kappa
    for I in range(6):
        for K in range(6):
            value = (
                M[I, K]
                - inv3 * ci[I] * rowc[K]
                - inv3 * colc[I] * ci[K]
                + ccMcc / 9.0 * ci[I] * ci[K]
            ) * j43
            # (2/3) tr(A) P-tilde, P-tilde = J^(-4/3) (C-bar^-1 (.) C-bar^-1 - 1/3 ci ci)
            odot = 0.0
            if I == K:
                odot = ci[MANDEL_I[I]] * ci[MANDEL_J[I]]
            value += (2.0 / 3.0) * trA * j43 * (odot - inv3 * ci[I] * ci[K])
            value -= (2.0 / 3.0) * Cinv_scale * (ci[I] * siso[K] + siso[I] * ci[K])
            # Volumetric: J p~ C^-1 x C^-1 - 2 J p C^-1 (.) C^-1.
            value += J * ptilde * j43 * ci[I] * ci[K] - 2.0 * J * pvol * j43 * odot
            value *= omD
            # Damage: -2 dD/dphi S_0 x dphi/dC.
            if isochoric_phi:
                dphi = j23 * (cc[K] - phi * phi / 3.0 * ci[K]) / phi
            else:
                dphi = cc[K] / (j23 * phi)  # C / phi, C = J^(2/3) C-bar
            value -= 2.0 * dD * s0[I] * dphi
            Ct[I, K] = value
    # Mandel -> full components in the eigenbasis: T[a, c, b, d] = C_acbd.
    for I in range(6):
        a, c = MANDEL_I[I], MANDEL_J[I]
        for K in range(6):
            b, d = MANDEL_I[K], MANDEL_J[K]
            value = Ct[I, K] / (MANDEL_WEIGHTS[I] * MANDEL_WEIGHTS[K])
            T[a, c, b, d] = value
            T[c, a, b, d] = value
            T[a, c, d, b] = value
            T[c, a, d, b] = value
    # G = F Q; dP_iJ/dF_kL = delta_ik S_JL + G_ia Q_Jc G_kb Q_Ld T_acbd, that is
    # R T R^T with T as a 9 x 9 matrix (ac, bd) and R = G (x) Q, R_(iJ),(ac) = G_ia Q_Jc.
    for i in range(3):
        for a in range(3):
            acc = 0.0
            for k in range(3):
                acc += F[i, k] * Q[k, a]
            G[i, a] = acc
    R = T1.reshape(9, 9)
    for i in range(3):
        for Jx in range(3):
            for a in range(3):
                for c in range(3):
                    R[3 * i + Jx, 3 * a + c] = G[i, a] * Q[Jx, c]
    M9 = T.reshape(9, 9)
    RM = T2.reshape(9, 9)
    for row in range(9):
        for col in range(9):
            acc = 0.0
            for k in range(9):
                acc += R[row, k] * M9[k, col]
            RM[row, col] = acc
    for row in range(9):
        i, Jx = row // 3, row % 3
        for col in range(9):
            k, L = col // 3, col % 3
            acc = S_ref[Jx, L] if i == k else 0.0
            for m in range(9):
                acc += RM[row, m] * R[col, m]
            dPdF[i, Jx, k, L] = acc


@njit(**_JIT)
def tangent_work():
    return (
        np.empty(6),
        np.empty(6),
        np.empty(6),
        np.empty(6),
        np.empty(6),
        np.empty(6),
        np.empty((6, 6)),
        np.empty((3, 3)),
        np.empty((3, 3, 3, 3)),
        np.empty((3, 3, 3, 3)),
    )
