r"""Uniaxial unconfined compression with the 3D material, and the literal form's uniaxial
reduction (thesis Ch. 5.4.1)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from mechanics._kernel import solve_intrinsic_time_increment
from mechanics._parameters import EndochronicParameters
from mechanics._uniaxial import model_stretch
from mechanics.material._material import EndochronicDamage, MaterialError

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}
_TRANSIENT_NEGLIGIBLE = 1e-17


def homogeneous_uniaxial(
    material: EndochronicDamage, strain: ArrayLike, *, tol: float = 1e-12, max_iter: int = 30
) -> np.ndarray:
    r"""Nominal stress of a homogeneous point of the 3D material in unconfined uniaxial
    compression: frictionless platens, laterally stress free (thesis Ch. 5.4.1).

    Parameters
    ----------
    material : EndochronicDamage
        With ``bulk_modulus=0`` the point is exactly incompressible,
        :math:`\mathbf F = \operatorname{diag}(\lambda_3^{-1/2}, \lambda_3^{-1/2}, \lambda_3)`,
        and the pressure is the Lagrange multiplier of :math:`S_{11} = 0` (Eq. 5.40).
        Otherwise the lateral stretch solves :math:`P_{11} = 0` by Newton's method with the
        material's tangent.
    strain : (n,) array_like of float
        Nominal strain path, compression positive (one material update per entry; the
        point starts virgin at 0).
    tol : float
        Newton tolerance on :math:`|P_{11}|` relative to :math:`\max(|P_{33}|, \mu)`
        (compressible); Newton also stops when its step reaches round-off.
    max_iter : int
        Newton iterations per step.

    Returns
    -------
    (n,) ndarray
        Nominal stress :math:`\sigma = -P_{33}`, MPa, compression positive.
    """
    lam3 = model_stretch(strain)
    state = material.initial_state(1)
    out = np.empty_like(lam3)
    lam1 = 1.0
    lam_prev = 1.0
    for n, lam in enumerate(lam3):
        if material.bulk_modulus == 0.0:
            F = np.diag([lam**-0.5, lam**-0.5, lam])[None]
            P, _, state = material.update(F, state, tangent=False)
            S = np.linalg.solve(F[0], P[0])
            out[n] = -lam * (S[2, 2] - S[0, 0] * lam**-3)
            continue
        lam1 *= (lam / lam_prev) ** -0.5
        for _ in range(max_iter):
            F = np.diag([lam1, lam1, lam])[None]
            P, dPdF, trial = material.update(F, state)
            residual = P[0, 0, 0]
            if abs(residual) <= tol * max(abs(P[0, 2, 2]), material.shear_modulus):
                break
            step = residual / (dPdF[0, 0, 0, 0, 0] + dPdF[0, 0, 0, 1, 1])
            lam1 -= step
            if abs(step) <= 4e-16 * lam1:
                # A stiff volumetric energy: P_11 is at its round-off (kappa * eps).
                F = np.diag([lam1, lam1, lam])[None]
                P, _, trial = material.update(F, state, tangent=False)
                break
        else:
            raise MaterialError(
                f"strain[{n}] = {1.0 - lam}: the lateral stress did not vanish in "
                f"{max_iter} Newton iterations (|P_11| = {abs(residual):.3g} MPa)"
            )
        state = trial
        out[n] = -P[0, 2, 2]
        lam_prev = lam
    return out


def literal_uniaxial(params: EndochronicParameters, strain: ArrayLike) -> np.ndarray:
    r"""Nominal stress of the literal 3D form (DEV inside Eq. 5.20) in uniaxial,
    incompressible, unconfined loading: its exact reduction, derived here.

    The counterpart of :func:`mechanics.simulate_uniaxial` (the thesis's Eqs 5.35–5.40,
    which the thesis-consistent form reduces to) for
    ``EndochronicDamage(params, form="literal")``; the same :math:`\phi`, :math:`D`,
    :math:`\Delta z` and :math:`z_\mathrm{ref}` (Eqs 5.13, 5.33, 5.34, 5.37, 5.38) and
    :math:`\tilde{\mathbf S}_j(0) = \mathbf 0`.

    Parameters
    ----------
    params : EndochronicParameters
    strain : (n,) array_like of float
        Nominal strain path, compression positive, < 1.

    Returns
    -------
    (n,) ndarray
        Nominal stress, MPa, compression positive.

    Notes
    -----
    Write the branch's driving stress as a function of the principal values :math:`c_a` of
    :math:`\mathbf C` (no constraint on :math:`J = \sqrt{c_1c_2c_3}`):

    .. math:: s_a = J^{-2/3} f(\bar c_a) - \frac{T}{3 c_a}, \qquad
              T = \sum_d g(\bar c_d), \quad \bar c_d = J^{-2/3}c_d,

    with :math:`f(x) = \sum_i\mu_{ij}x^{\alpha_{ij}/2-1}` and :math:`g(x) = x f(x)`
    (Eqs 5.20, 5.21). For a coaxial (uniaxial) state only the normal block of
    :math:`\bar{\mathbb C}_j = 2\partial\mathbf s/\partial\mathbf C` acts,
    :math:`\bar{\mathbb C}_{aabb} = 2\,\partial s_a/\partial c_b`; at :math:`J = 1`,

    .. math:: \frac{\partial s_a}{\partial c_b} = -\frac{f(c_a)}{3c_b}
              + f'(c_a)\Big(\delta_{ab} - \frac{c_a}{3c_b}\Big)
              - \frac{1}{3c_a}\Big(g'(c_b) - \frac{1}{3c_b}\sum_d g'(c_d)c_d\Big)
              + \frac{T\delta_{ab}}{3c_a^2}.

    With :math:`c = (\lambda_3^{-1}, \lambda_3^{-1}, \lambda_3^2)` (Eq. 5.35), Eq. 5.31 for
    the 11 and 33 components, :math:`Y_a = s_a - \tilde S_a` and
    :math:`X_a = f_e(c_a) + \sum_j [s_a - \frac{1}{2\mu_j}\sum_b\bar{\mathbb C}_{aabb}Y_b]`,
    the pressure of :math:`S_{11} = 0` gives
    :math:`\sigma = (1 - D)(X_1\lambda_3^{-2} - \lambda_3 X_3)`.
    """
    lam3 = model_stretch(strain)
    out = np.empty_like(lam3)
    N, P = params.N, params.P
    _literal_integrate(
        lam3,
        np.array(params.mu, dtype=np.float64),
        np.array(params.alpha, dtype=np.float64),
        np.array(params.branch_mu, dtype=np.float64).reshape(N, P),
        np.array(params.branch_alpha, dtype=np.float64).reshape(N, P),
        np.array(params.gamma, dtype=np.float64).reshape(N),
        params.c,
        params.s,
        params.beta_c,
        params.beta_s,
        params.m,
        params.p,
        params.damage,
        out,
    )
    return out


@njit(**_JIT)
def _ogden(x, mu, alpha):
    """f(x), f'(x), g(x) = x f(x), g'(x) for f = sum mu x^(alpha/2 - 1)."""
    f = 0.0
    df = 0.0
    dg = 0.0
    for i in range(mu.shape[0]):
        b = 0.5 * alpha[i] - 1.0
        t = mu[i] * x**b
        f += t
        df += b * t / x
        dg += (b + 1.0) * t
    return f, df, x * f, dg


@njit(**_JIT)
def _literal_integrate(
    lam3, mu, alpha, branch_mu, branch_alpha, gamma, c, s, beta_c, beta_s, m, p, damage, out
):
    N = branch_mu.shape[0]
    inv_2mu = np.empty(N)
    for j in range(N):
        acc = 0.0
        for i in range(branch_mu.shape[1]):
            acc += branch_mu[j, i] * branch_alpha[j, i]
        inv_2mu[j] = 1.0 / acc
    st = np.zeros((N, 2))  # S~_11, S~_33
    s_old = np.zeros((N, 2))  # s_1, s_3 at the previous step: 0 at the identity
    cv = np.empty(3)
    fa = np.empty(3)
    dfa = np.empty(3)
    ga = np.empty(3)
    dga = np.empty(3)
    sa = np.empty(3)
    K = np.empty((3, 3))
    lam_old = 1.0
    z = 0.0
    z_ref = 0.0
    phi_old = math.sqrt(3.0)
    phi_max = phi_old
    last_sign = 0.0
    for n in range(lam3.shape[0]):
        lam = lam3[n]
        cv[0] = cv[1] = 1.0 / lam
        cv[2] = lam * lam
        phi = math.sqrt(lam**4 + 2.0 / lam**2)  # 5.37
        d11 = 1.0 / lam - 1.0 / lam_old
        d33 = lam * lam - lam_old * lam_old
        dC = math.sqrt(2.0 * d11 * d11 + d33 * d33)  # 5.38
        dz = 0.0
        if dC > 0.0:
            dphi = phi - phi_old
            sign = 1.0 if dphi > 0.0 else (-1.0 if dphi < 0.0 else 0.0)
            if sign * last_sign < 0.0:
                z_ref = z
            if sign != 0.0:
                last_sign = sign
            f_inf = c / (s - (s - 1.0) * math.exp(-beta_s * z_ref))
            kE = (f_inf - 1.0) * math.exp(-beta_c * (z - z_ref))
            if abs(kE) <= _TRANSIENT_NEGLIGIBLE * min(f_inf, 1.0):
                dz = dC / f_inf
            else:
                dz, _ = solve_intrinsic_time_increment(dC, kE, f_inf, 0.5 * beta_c)
        z += dz
        phi_max = max(phi_max, phi)
        D = 0.0
        if damage and phi < phi_max:
            D = math.tanh((phi_max - phi) / m) ** p
        X1 = 0.0
        X3 = 0.0
        for a in (0, 2):
            f, _, _, _ = _ogden(cv[a], mu, alpha)
            if a == 0:
                X1 += f
            else:
                X3 += f
        for j in range(N):
            T = 0.0
            S_g = 0.0
            for a in range(3):
                fa[a], dfa[a], ga[a], dga[a] = _ogden(cv[a], branch_mu[j], branch_alpha[j])
                T += ga[a]
                S_g += dga[a] * cv[a]
            for a in range(3):
                sa[a] = fa[a] - T / (3.0 * cv[a])
            for a in range(3):
                for b in range(3):
                    delta = 1.0 if a == b else 0.0
                    dsa = (
                        -fa[a] / (3.0 * cv[b])
                        + dfa[a] * (delta - cv[a] / (3.0 * cv[b]))
                        - (dga[b] - S_g / (3.0 * cv[b])) / (3.0 * cv[a])
                        + T * delta / (3.0 * cv[a] * cv[a])
                    )
                    K[a, b] = 2.0 * dsa
            h = dz / (2.0 * gamma[j])
            st[j, 0] = ((1.0 - h) * st[j, 0] + sa[0] - s_old[j, 0]) / (1.0 + h)
            st[j, 1] = ((1.0 - h) * st[j, 1] + sa[2] - s_old[j, 1]) / (1.0 + h)
            s_old[j, 0] = sa[0]
            s_old[j, 1] = sa[2]
            Y1 = sa[0] - st[j, 0]
            Y3 = sa[2] - st[j, 1]
            X1 += sa[0] - inv_2mu[j] * ((K[0, 0] + K[0, 1]) * Y1 + K[0, 2] * Y3)
            X3 += sa[2] - inv_2mu[j] * ((K[2, 0] + K[2, 1]) * Y1 + K[2, 2] * Y3)
        out[n] = (1.0 - D) * (X1 / (lam * lam) - lam * X3)
        lam_old = lam
        phi_old = phi
