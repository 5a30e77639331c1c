r"""Numba kernel of the 3D endochronic-damage update (thesis Ch. 5.2–5.3), per material point.

One call advances every point from its state at step :math:`n` to :math:`n+1` for a given
deformation gradient and returns the first Piola–Kirchhoff stress, the consistent algorithmic
tangent and the new state. Points are independent and run in parallel chunks; each chunk
allocates its scratch arrays once.

Layout of the state vector of a point (``state[k]``; tensors as the six components
11, 22, 33, 23, 13, 12 of a symmetric matrix):

==============  ==============================================================
0–5             :math:`\bar{\mathbf C}_n`
6               :math:`\phi_n`, :math:`|\bar{\mathbf C}_n|` or :math:`|\mathbf C_n|`
7               :math:`\phi^\mathrm{max}_n`
8, 9            :math:`z_n`, :math:`z_{\mathrm{ref},n}`
10              sign of the last nonzero increment of :math:`\phi` (Eq. 5.34)
11              damage :math:`D_n`
12 + 12j ...    :math:`\tilde{\mathbf S}^i_{j,n}` (6), then the driving stress of branch
                :math:`j` at step :math:`n` (6) that Eq. 5.31 differences
==============  ==============================================================
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from mechanics._kernel import solve_intrinsic_time_increment
from mechanics.material._spectral import eigh3, matrix_function
from mechanics.material._tangent import (
    MANDEL_I,
    MANDEL_J,
    MANDEL_WEIGHTS,
    SQRT2,
    consistent_tangent,
    tangent_work,
)

N_HEADER = 12
PER_BRANCH = 12
_TRANSIENT_NEGLIGIBLE = 1e-17
# Relative perturbation of F for the central-difference tangent of the literal form.
_FD_STEP = 1e-6
_CHUNK = 64
_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}
# Functions that allocate nothing compile without numba's reference counting (a private
# but long-standing numba option): every array they touch then costs no NRT call.
_NO_NRT = {**_JIT, "_nrt": False}


def n_state(n_branches: int) -> int:
    """Number of state variables per material point for N branches."""
    return N_HEADER + PER_BRANCH * n_branches


@njit(inline="always", **_NO_NRT)
def _load_sym(v, off, X):
    X[0, 0] = v[off]
    X[1, 1] = v[off + 1]
    X[2, 2] = v[off + 2]
    X[1, 2] = X[2, 1] = v[off + 3]
    X[0, 2] = X[2, 0] = v[off + 4]
    X[0, 1] = X[1, 0] = v[off + 5]


@njit(inline="always", **_NO_NRT)
def _store_sym(X, v, off):
    v[off] = X[0, 0]
    v[off + 1] = X[1, 1]
    v[off + 2] = X[2, 2]
    v[off + 3] = X[1, 2]
    v[off + 4] = X[0, 2]
    v[off + 5] = X[0, 1]


@njit(inline="always", **_NO_NRT)
def _rotate(Q, X, out, to_eigen):
    """out = Q^T X Q (to_eigen) or Q X Q^T, for symmetric X."""
    t00 = t01 = t02 = t10 = t11 = t12 = t20 = t21 = t22 = 0.0
    if to_eigen:
        # T = X Q, out = Q^T T
        t00 = X[0, 0] * Q[0, 0] + X[0, 1] * Q[1, 0] + X[0, 2] * Q[2, 0]
        t01 = X[0, 0] * Q[0, 1] + X[0, 1] * Q[1, 1] + X[0, 2] * Q[2, 1]
        t02 = X[0, 0] * Q[0, 2] + X[0, 1] * Q[1, 2] + X[0, 2] * Q[2, 2]
        t10 = X[1, 0] * Q[0, 0] + X[1, 1] * Q[1, 0] + X[1, 2] * Q[2, 0]
        t11 = X[1, 0] * Q[0, 1] + X[1, 1] * Q[1, 1] + X[1, 2] * Q[2, 1]
        t12 = X[1, 0] * Q[0, 2] + X[1, 1] * Q[1, 2] + X[1, 2] * Q[2, 2]
        t20 = X[2, 0] * Q[0, 0] + X[2, 1] * Q[1, 0] + X[2, 2] * Q[2, 0]
        t21 = X[2, 0] * Q[0, 1] + X[2, 1] * Q[1, 1] + X[2, 2] * Q[2, 1]
        t22 = X[2, 0] * Q[0, 2] + X[2, 1] * Q[1, 2] + X[2, 2] * Q[2, 2]
        for a in range(3):
            qa0, qa1, qa2 = Q[0, a], Q[1, a], Q[2, a]
            out[a, 0] = qa0 * t00 + qa1 * t10 + qa2 * t20
            out[a, 1] = qa0 * t01 + qa1 * t11 + qa2 * t21
            out[a, 2] = qa0 * t02 + qa1 * t12 + qa2 * t22
    else:
        # T = X Q^T, out = Q T
        t00 = X[0, 0] * Q[0, 0] + X[0, 1] * Q[0, 1] + X[0, 2] * Q[0, 2]
        t01 = X[0, 0] * Q[1, 0] + X[0, 1] * Q[1, 1] + X[0, 2] * Q[1, 2]
        t02 = X[0, 0] * Q[2, 0] + X[0, 1] * Q[2, 1] + X[0, 2] * Q[2, 2]
        t10 = X[1, 0] * Q[0, 0] + X[1, 1] * Q[0, 1] + X[1, 2] * Q[0, 2]
        t11 = X[1, 0] * Q[1, 0] + X[1, 1] * Q[1, 1] + X[1, 2] * Q[1, 2]
        t12 = X[1, 0] * Q[2, 0] + X[1, 1] * Q[2, 1] + X[1, 2] * Q[2, 2]
        t20 = X[2, 0] * Q[0, 0] + X[2, 1] * Q[0, 1] + X[2, 2] * Q[0, 2]
        t21 = X[2, 0] * Q[1, 0] + X[2, 1] * Q[1, 1] + X[2, 2] * Q[1, 2]
        t22 = X[2, 0] * Q[2, 0] + X[2, 1] * Q[2, 1] + X[2, 2] * Q[2, 2]
        for a in range(3):
            qa0, qa1, qa2 = Q[a, 0], Q[a, 1], Q[a, 2]
            out[a, 0] = qa0 * t00 + qa1 * t10 + qa2 * t20
            out[a, 1] = qa0 * t01 + qa1 * t11 + qa2 * t21
            out[a, 2] = qa0 * t02 + qa1 * t12 + qa2 * t22


@njit(inline="always", **_NO_NRT)
def _mandel(X, v):
    for I in range(6):
        v[I] = MANDEL_WEIGHTS[I] * X[MANDEL_I[I], MANDEL_J[I]]


@njit(**_NO_NRT)
def _update_point(
    F,
    s_in,
    s_out,
    P,
    dPdF,
    tangent,
    literal,
    mu_e,
    beta_e,
    bmu,
    bbeta,
    inv_mu,
    inv_2gamma,
    c_,
    s_,
    beta_c,
    beta_s,
    m,
    p,
    damage,
    kappa,
    isochoric_phi,
    forced,
    w,
    w2,
):
    """One point, one step; returns 0, or 1 when det F <= 0 (outputs NaN).

    ``forced``: -1 decides the reversal of Eq. 5.34 from F; 0 or 1 impose no reversal or a
    reversal at this step.
    """
    (C, Cb, dCb, Q, cv, lc, fv, f1, f2, taylor, half_f2, A, X, Y, Ye, Sh, St, g, M, v6b) = w
    N = bmu.shape[0]

    # Kinematics: C = F^T F, J = det F, C-bar = J^(-2/3) C (Ch. 5.2.1).
    J = (
        F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
        - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
        + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0])
    )
    if not J > 0.0:
        for i in range(3):
            for k in range(3):
                P[i, k] = np.nan
        s_out[:] = np.nan
        return 1
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for k in range(3):
                acc += F[k, a] * F[k, b]
            C[a, b] = acc
    j23 = J ** (-2.0 / 3.0)
    phi = 0.0
    dC = 0.0
    _load_sym(s_in, 0, X)
    for a in range(3):
        for b in range(3):
            Cb[a, b] = j23 * C[a, b]
            dCb[a, b] = Cb[a, b] - X[a, b]
            phi += Cb[a, b] * Cb[a, b] if isochoric_phi else C[a, b] * C[a, b]
            dC += dCb[a, b] * dCb[a, b]
    phi = math.sqrt(phi)  # Eq. 5.14 with |C-bar| or |C|
    dC = math.sqrt(dC)  # |C-bar_n+1 - C-bar_n| of Eq. 5.33

    # Intrinsic time (5.33) with the reversal rule (5.34), judged against the last nonzero
    # increment of phi so that a hold does not hide a reversal.
    z = s_in[8]
    z_ref = s_in[9]
    last_sign = s_in[10]
    dz = 0.0
    slope = 1.0
    if dC > 0.0:
        dphi = phi - s_in[6]
        sign = 1.0 if dphi > 0.0 else (-1.0 if dphi < 0.0 else 0.0)
        if forced < 0:
            reverse = sign * last_sign < 0.0
            new_sign = sign if sign != 0.0 else last_sign
        elif forced == 1:
            # A reversal imposed by the caller (a frozen decision of an FE iteration).
            reverse = last_sign != 0.0
            new_sign = -last_sign if reverse else sign
        else:
            reverse = False
            new_sign = last_sign if last_sign != 0.0 else sign
        if reverse:
            z_ref = z
        last_sign = new_sign
        f_inf = c_ / (s_ - (s_ - 1.0) * math.exp(-beta_s * z_ref))
        kE = (f_inf - 1.0) * math.exp(-beta_c * (z - z_ref))
        half_beta = 0.5 * beta_c
        if abs(kE) <= _TRANSIENT_NEGLIGIBLE * min(f_inf, 1.0):
            dz = dC / f_inf
            slope = f_inf
        else:
            dz, _ = solve_intrinsic_time_increment(dC, kE, f_inf, half_beta)
            kq = kE * math.exp(-half_beta * dz)
            slope = f_inf - kq + dz * kq * half_beta  # d/d(dz) of Eq. 5.33

    # Damage (5.13, 5.15): D = 0 while phi = phi_max.
    phi_max = max(s_in[7], phi)
    D = 0.0
    omD = 1.0  # 1 - D, accurate also where D is within round-off of 1
    dD = 0.0  # dD/dphi
    if damage and phi < phi_max:
        # tanh x = (1 - u)/(1 + u), u = exp(-2x): log tanh x without cancellation.
        x = (phi_max - phi) / m
        u = math.exp(-2.0 * x)
        om_u = -math.expm1(-2.0 * x)
        log_t = (math.log1p(-u) if u < 0.5 else math.log(om_u)) - math.log1p(u)
        D = math.exp(p * log_t)
        omD = -math.expm1(p * log_t)
        dD = -p * D * 4.0 * u / (om_u * (1.0 + u)) / m

    # Spectral decomposition of C-bar; the elastic branch (5.10) as f_e(C-bar).
    eigh3(Cb, cv, Q)
    for a in range(3):
        lc[a] = math.log(cv[a])
    matrix_function(cv, lc, mu_e, beta_e, 0, False, fv, f1, f2, taylor, half_f2)
    for a in range(3):
        for b in range(3):
            A[a, b] = 0.0
            g[a, b] = f1[a, b]
        A[a, a] = fv[a]
    if literal:
        for a in range(3):
            for b in range(3):
                g[a, b] = 0.0  # the literal branch stresses, summed
    if tangent and not literal:
        for I in range(6):
            for K in range(6):
                M[I, K] = 0.0
        _rotate(Q, dCb, Ye, True)
        _mandel(Ye, v6b)  # Delta C-bar in the eigenbasis, Mandel

    inv3 = 1.0 / 3.0
    for j in range(N):
        off = N_HEADER + PER_BRANCH * j
        matrix_function(
            cv, lc, bmu, bbeta, j, tangent and not literal, fv, f1, f2, taylor, half_f2
        )
        h = dz * inv_2gamma[j]
        # Driving stress of branch j in the eigenbasis: f_j(C-bar) (thesis-consistent form)
        # or J^(-2/3) DEV f_j(C-bar) (literal Eq. 5.20).
        trj = 0.0
        for a in range(3):
            trj += fv[a] * cv[a]
        for a in range(3):
            for b in range(3):
                X[a, b] = 0.0
            X[a, a] = fv[a] if not literal else j23 * (fv[a] - inv3 * trj / cv[a])
        _rotate(Q, X, Sh, False)
        # Midpoint update of the internal variable (5.31): S~_n+1 from S~_n and the change
        # of the driving stress.
        _load_sym(s_in, off, St)
        _load_sym(s_in, off + 6, Y)
        for a in range(3):
            for b in range(3):
                St_new = ((1.0 - h) * St[a, b] + Sh[a, b] - Y[a, b]) / (1.0 + h)
                Y[a, b] = St[a, b] + St_new  # kept for the tangent: S~_n + S~_n+1
                St[a, b] = St_new
        _store_sym(St, s_out, off)
        _store_sym(Sh, s_out, off + 6)
        # Y_j = driving stress - S~_n+1, in the eigenbasis.
        for a in range(3):
            for b in range(3):
                Sh[a, b] -= St[a, b]
        _rotate(Q, Sh, Ye, True)
        if not literal:
            # A += f_j - (1/mu_j) Df_j[Y_j]: the branch stress of Eqs 5.28-5.29 before DEV.
            for a in range(3):
                A[a, a] += fv[a]
                for b in range(3):
                    A[a, b] -= inv_mu[j] * f1[a, b] * Ye[a, b]
            if tangent:
                rh = h / (1.0 + h) * inv_mu[j]
                for a in range(3):
                    for b in range(3):
                        g[a, b] += f1[a, b] - rh * f1[a, b] * f1[a, b]
                # -(2/mu_j) D^2 f_j[Y_j, X] for each Mandel basis tensor X.
                for K in range(6):
                    ck, dk = MANDEL_I[K], MANDEL_J[K]
                    for I in range(6):
                        a, b = MANDEL_I[I], MANDEL_J[I]
                        if K < 3:
                            zab = 0.0
                            if b == ck:
                                zab += f2[a, ck, b] * Ye[a, ck]
                            if a == ck:
                                zab += f2[a, ck, b] * Ye[ck, b]
                        else:
                            zab = 0.0
                            if b == dk:
                                zab += f2[a, ck, b] * Ye[a, ck]
                            if b == ck:
                                zab += f2[a, dk, b] * Ye[a, dk]
                            if a == ck:
                                zab += f2[a, dk, b] * Ye[dk, b]
                            if a == dk:
                                zab += f2[a, ck, b] * Ye[ck, b]
                            zab /= SQRT2
                        M[I, K] -= 2.0 * inv_mu[j] * MANDEL_WEIGHTS[I] * zab
                # Through Delta z: dY = ... + (S~_n + S~_n+1)/(1 + h) dh, dh = d(dz)/2 gamma,
                # d(dz) = (Delta C-bar : dC-bar) / (slope |Delta C-bar|).
                if dC > 0.0:
                    _rotate(Q, Y, X, True)
                    coef = 2.0 * inv_mu[j] * inv_2gamma[j] / ((1.0 + h) * slope * dC)
                    for I in range(6):
                        a, b = MANDEL_I[I], MANDEL_J[I]
                        uI = MANDEL_WEIGHTS[I] * f1[a, b] * X[a, b]
                        for K in range(6):
                            M[I, K] -= coef * uI * v6b[K]
        else:
            # Literal form: S_j = S_iso,j - (1/2 mu_j) C-bar_j : (S_iso,j - S~_j), with
            # C-bar_j = 2 dS_iso,j/dC of S_iso,j = J^(-2/3) P : f_j(C-bar) (5.20, 5.28, 5.30).
            _branch_literal(cv, fv, f1, trj, j23, Ye, inv_mu[j], g, X)

    # Isochoric stress J^(-2/3) DEV(A) (5.6, 5.29), volumetric J U'(J) C^-1 (5.5), the
    # literal branch stresses (already deviatoric by Eq. 5.20), damage (5.3).
    trA = 0.0
    for a in range(3):
        trA += A[a, a] * cv[a]
    pvol = kappa * (J - 1.0)
    for a in range(3):
        for b in range(3):
            X[a, b] = j23 * A[a, b] + (g[a, b] if literal else 0.0)
        X[a, a] += (J * pvol - inv3 * trA) * j23 / cv[a]
    for a in range(3):
        for b in range(3):
            X[a, b] *= omD  # S in the eigenbasis
    _rotate(Q, X, Sh, False)
    for i in range(3):
        for k in range(3):
            acc = 0.0
            for a in range(3):
                acc += F[i, a] * Sh[a, k]
            P[i, k] = acc

    _store_sym(Cb, s_out, 0)
    s_out[6] = phi
    s_out[7] = phi_max
    s_out[8] = z + dz
    s_out[9] = z_ref
    s_out[10] = last_sign
    s_out[11] = D

    if tangent and not literal:
        consistent_tangent(
            F, Q, cv, A, g, M, trA, j23, J, pvol, kappa, omD, dD, phi, isochoric_phi, Sh,
            dPdF, w2,
        )  # fmt: skip
    return 0


@njit(**_NO_NRT)
def _branch_literal(cv, fv, f1, trj, j23, Ye, inv_mu_j, B, X):
    r"""Add the literal inelastic stress of one branch (Eq. 5.28) to B (eigenbasis).

    With :math:`\mathbf s = J^{-2/3}\mathbb P : \hat{\mathbf S}`, the tangent applied to
    :math:`\mathbf Y` is (Holzapfel 2000, Eq. 6.168, in the eigenbasis of
    :math:`\bar{\mathbf C}`, :math:`\mathbb P = \mathbb I - \frac13 \bar{\mathbf C}^{-1}
    \otimes\bar{\mathbf C}`)

    .. math:: \bar{\mathbb C} : \mathbf Y = J^{-4/3}\mathbb P : (2 f^{[1]}\circ
              (\mathbb P^T : \mathbf Y)) + \tfrac23 \operatorname{tr}_j J^{-4/3}
              (\bar{\mathbf C}^{-1}\mathbf Y\bar{\mathbf C}^{-1} - \tfrac13
              (\bar{\mathbf C}^{-1}:\mathbf Y)\bar{\mathbf C}^{-1})
              - \tfrac23 J^{-2/3}(\bar{\mathbf C}^{-1}(\mathbf s:\mathbf Y)
              + \mathbf s(\bar{\mathbf C}^{-1}:\mathbf Y))

    with :math:`\operatorname{tr}_j = \hat{\mathbf S}_j : \bar{\mathbf C}` and
    :math:`\mathbf Y = \mathbf s - \tilde{\mathbf S}_j` (``Ye``, eigenbasis).
    """
    inv3 = 1.0 / 3.0
    # s (driving stress) in the eigenbasis is diagonal.
    ciY = 0.0
    sY = 0.0
    cY = 0.0
    for a in range(3):
        ciY += Ye[a, a] / cv[a]
    for a in range(3):
        sa = j23 * (fv[a] - inv3 * trj / cv[a])
        sY += sa * Ye[a, a]
    # P^T : Y = Y - (1/3) C-bar (C-bar^-1 : Y)
    for a in range(3):
        for b in range(3):
            X[a, b] = Ye[a, b]
        X[a, a] -= inv3 * cv[a] * ciY
    for a in range(3):
        for b in range(3):
            X[a, b] *= 2.0 * f1[a, b]
    for a in range(3):
        cY += cv[a] * X[a, a]
    # P : X = X - (1/3) C-bar^-1 (C-bar : X); then the other terms.
    j43 = j23 * j23
    for a in range(3):
        for b in range(3):
            term = j43 * X[a, b] + (2.0 / 3.0) * trj * j43 * Ye[a, b] / (cv[a] * cv[b])
            if a == b:
                sa = j23 * (fv[a] - inv3 * trj / cv[a])
                term -= j43 * inv3 * cY / cv[a]
                term -= (2.0 / 3.0) * trj * j43 * inv3 * ciY / cv[a]
                term -= (2.0 / 3.0) * j23 * (sY / cv[a] + sa * ciY)
            # S_j^i = s - (1/2 mu_j) C-bar_j : Y
            B[a, b] -= 0.5 * inv_mu_j * term
        B[a, a] += j23 * (fv[a] - inv3 * trj / cv[a])


@njit(**_JIT)
def _work():
    return (
        np.empty((3, 3)),  # C
        np.empty((3, 3)),  # Cb
        np.empty((3, 3)),  # dCb
        np.empty((3, 3)),  # Q
        np.empty(3),  # cv
        np.empty(3),  # lc
        np.empty(3),  # fv
        np.empty((3, 3)),  # f1
        np.empty((3, 3, 3)),  # f2
        np.empty(8),  # taylor
        np.empty(3),  # half_f2
        np.empty((3, 3)),  # A
        np.empty((3, 3)),  # X
        np.empty((3, 3)),  # Y
        np.empty((3, 3)),  # Ye
        np.empty((3, 3)),  # Sh
        np.empty((3, 3)),  # St
        np.empty((3, 3)),  # g
        np.empty((6, 6)),  # M
        np.empty(6),  # v6b
    )


@njit(**_NO_NRT)
def _update_range(
    q0, q1, F, state, P, dPdF, new_state, tangent, literal, mu_e, beta_e, bmu, bbeta, inv_mu,
    inv_2gamma, c_, s_, beta_c, beta_s, m, p, damage, kappa, isochoric_phi, reversal, w, w2,
    Fp, Pp, sp,
):  # fmt: skip
    """Points q0 <= q < q1 of :func:`_update_points` with the scratch arrays of one chunk;
    returns the number with det F <= 0. Compiled without reference counting (it allocates
    nothing): the views F[q], state[q], ... then cost nothing."""
    bad = 0
    for q in range(q0, q1):
        numeric = tangent and literal
        forced = reversal[q] if reversal.shape[0] else -1
        bad += _update_point(
            F[q], state[q], new_state[q], P[q], dPdF[q], tangent and not literal, literal,
            mu_e, beta_e, bmu, bbeta, inv_mu, inv_2gamma,
            c_, s_, beta_c, beta_s, m, p, damage, kappa, isochoric_phi, forced, w, w2,
        )  # fmt: skip
        if numeric:
            # Central differences of the stress update: the literal form's consistent
            # tangent would need third derivatives of the DEV-ed branch stress.
            scale = 0.0
            for i in range(3):
                for k in range(3):
                    scale = max(scale, abs(F[q, i, k]))
            step = _FD_STEP * scale
            for k in range(3):
                for L in range(3):
                    for sgn in (1.0, -1.0):
                        for i in range(3):
                            for Jx in range(3):
                                Fp[i, Jx] = F[q, i, Jx]
                        Fp[k, L] += sgn * step
                        _update_point(
                            Fp, state[q], sp, Pp, dPdF[q], False, True,
                            mu_e, beta_e, bmu, bbeta, inv_mu, inv_2gamma,
                            c_, s_, beta_c, beta_s, m, p, damage, kappa, isochoric_phi,
                            forced, w, w2,
                        )  # fmt: skip
                        for i in range(3):
                            for Jx in range(3):
                                if sgn > 0.0:
                                    dPdF[q, i, Jx, k, L] = Pp[i, Jx]
                                else:
                                    dPdF[q, i, Jx, k, L] = (dPdF[q, i, Jx, k, L] - Pp[i, Jx]) / (
                                        2.0 * step
                                    )
    return bad


def _update_points(
    F,
    state,
    P,
    dPdF,
    new_state,
    tangent,
    literal,
    mu_e,
    beta_e,
    bmu,
    bbeta,
    inv_mu,
    inv_2gamma,
    c_,
    s_,
    beta_c,
    beta_s,
    m,
    p,
    damage,
    kappa,
    isochoric_phi,
    reversal,
):
    r"""Advance every point by one step (thesis Ch. 5.3), in place.

    Parameters
    ----------
    F : (n, 3, 3) float64 ndarray
        Deformation gradients at step n+1.
    state : (n, n_state) float64 ndarray
        States at step n (read only).
    P, dPdF, new_state : (n, 3, 3), (n, 3, 3, 3, 3), (n, n_state) float64 ndarray
        Receive the first Piola–Kirchhoff stress, the tangent (when ``tangent``) and the
        states at step n+1.
    tangent, literal : bool
        Compute the tangent; use the literal form (DEV inside Eq. 5.20) rather than the
        thesis-consistent one (DEV of the assembled branch stress).
    mu_e, beta_e : (1, M) float64 ndarray
        Elastic Ogden branch, :math:`\beta = \alpha/2 - 1`.
    bmu, bbeta : (N, P) float64 ndarray
        Endochronic branches.
    inv_mu, inv_2gamma : (N,) float64 ndarray
        :math:`1/\mu_j` (Eq. 5.24) and :math:`1/2\gamma_j`.
    c_, s_, beta_c, beta_s, m, p : float
        Scale function (5.27) and damage (5.13) parameters.
    damage : bool
    kappa : float
        Bulk modulus of :math:`U(J) = \kappa (J - 1)^2/2`, MPa (0: no volumetric energy).
    isochoric_phi : bool
        Deformation measure of the damage (Eqs 5.13-5.15, 5.34): :math:`|\bar{\mathbf C}|`
        or :math:`|\mathbf C|`.
    reversal : (n,) or (0,) int8 ndarray
        Per point, -1 to decide the reversal of Eq. 5.34 from F, 0 or 1 to impose none or
        one; empty: decide everywhere.

    Returns
    -------
    int
        Number of points with det F <= 0 (their outputs are NaN).
    """
    n = F.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    bad = np.zeros(n_chunks, dtype=np.int64)
    for chunk in prange(n_chunks):
        bad[chunk] = _update_range(
            chunk * _CHUNK, min(n, (chunk + 1) * _CHUNK), F, state, P, dPdF, new_state,
            tangent, literal, mu_e, beta_e, bmu, bbeta, inv_mu, inv_2gamma,
            c_, s_, beta_c, beta_s, m, p, damage, kappa, isochoric_phi, reversal,
            _work(), tangent_work(), np.empty((3, 3)), np.empty((3, 3)), np.empty(state.shape[1]),
        )  # fmt: skip
    return bad.sum()


update_points = njit(parallel=True, **_JIT)(_update_points)
# Small batches (a finite-element iteration) run on the calling thread: a parallel region
# costs a thread wake-up per call, and waits for a descheduled thread on a loaded machine.
update_points_serial = njit(**_JIT)(_update_points)
#: Points from which :func:`update_points` runs in parallel.
PARALLEL_POINTS = 20_000
