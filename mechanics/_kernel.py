r"""Numba kernel of the uniaxial endochronic-damage model (thesis Ch. 5.3, 5.4.1).

The kernel is a pure function on flat float64 arrays so that a calibration can call it
millions of times without Python overhead: it allocates a few length-N work arrays once per
call and nothing inside the loop over load steps. Per step it takes one logarithm of
:math:`\lambda_3` and one exponential per Ogden term, :math:`r = \lambda^{-\alpha/2}`;
every other power of the stretch follows by products (:math:`\lambda^\alpha = r^{-2}`,
:math:`\lambda^{1-\alpha/2} = \lambda r`, :math:`\lambda^{\alpha-2} = \lambda^\alpha/\lambda^2`,
:math:`\lambda^{2-\alpha/2} = \lambda^2 r`, :math:`\lambda^{\alpha-4} =
\lambda^\alpha/\lambda^4`). The intrinsic-time factor
:math:`E = e^{-\beta_c (z - z_\mathrm{ref})}` is carried from step to step, and the
damage uses :math:`\tanh` from one exponential.

History rows written by :func:`uniaxial_history` (``HISTORY_ROWS``): damage :math:`D`,
intrinsic time :math:`z`, :math:`z_\mathrm{ref}`, scale function :math:`f(z)`,
:math:`\phi` and :math:`\phi^\mathrm{max}`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

HISTORY_ROWS = ("damage", "z", "z_ref", "f", "phi", "phi_max")

# A transient term (f_inf - 1) E of Eq. 5.27 below 1e-17 f leaves f = f_inf to round-off.
_TRANSIENT_NEGLIGIBLE = 1e-17
# Newton stops when a step is below 1e-9 of the root: its error is then O(1e-18).
_NEWTON_RTOL = 1e-9
_BISECTION_RTOL = 4e-16
_NEWTON_MAXITER = 200
# IEEE semantics except fused multiply-add; no ZeroDivisionError checks in the loop; the
# GIL is released so that threads can run several simulations at once.
_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}


@njit(**_JIT)
def solve_intrinsic_time_increment(dC, kE, f_inf, half_beta):
    r"""Intrinsic time increment :math:`\Delta z` from the midpoint rule, Eq. 5.33.

    Solves :math:`g(\Delta z) = \Delta z\,[f_\infty - k E\, e^{-\beta_c \Delta z/2}]
    - |\Delta\bar{\mathbf C}| = 0` with :math:`k = f_\infty - 1` and
    :math:`E = e^{-\beta_c (z_n - z_{\mathrm{ref},n+1})}`, by Newton's method kept inside
    the bracket :math:`[|\Delta\bar{\mathbf C}|/\max(f_\infty, 1),
    |\Delta\bar{\mathbf C}|/\min(f_\infty, 1)]` (f lies between 1 and :math:`f_\infty`)
    with a bisection fallback. The start is the root of the equation with
    :math:`e^{-\beta_c\Delta z/2}` linearised, which lies within
    :math:`O((\beta_c \Delta z)^2)` of the solution (:math:`\Delta z_0 =
    |\Delta\bar{\mathbf C}|/f(z_n)` when that root does not exist).

    Parameters
    ----------
    dC : float
        :math:`|\bar{\mathbf C}_{n+1} - \bar{\mathbf C}_n| > 0` (Eq. 5.38).
    kE : float
        :math:`(f_\infty - 1)\, e^{-\beta_c (z_n - z_{\mathrm{ref},n+1})}`.
    f_inf : float
        Saturation value :math:`c/(s - (s - 1)e^{-\beta_s z_\mathrm{ref}})` of Eq. 5.27.
    half_beta : float
        :math:`\beta_c / 2`.

    Returns
    -------
    dz : float
        :math:`\Delta z`.
    decay : float
        :math:`e^{-\beta_c \Delta z}`, which advances :math:`E` to the next step.

    Notes
    -----
    .. math:: \Delta z \left[f_\infty - (f_\infty - 1)
              e^{-\beta_c (z_n + \Delta z/2 - z_{\mathrm{ref},n+1})}\right]
              - |\bar{\mathbf C}_{n+1} - \bar{\mathbf C}_n| = 0 \qquad (5.33)
    """
    F0 = f_inf - kE
    lo = dC / max(f_inf, 1.0)
    hi = dC / min(f_inf, 1.0)
    slope0 = kE * half_beta
    disc = F0 * F0 + 4.0 * slope0 * dC
    dz = 2.0 * dC / (F0 + math.sqrt(disc)) if disc >= 0.0 else dC / F0
    if not lo <= dz <= hi:
        dz = dC / F0
    for _ in range(_NEWTON_MAXITER):
        q = math.exp(-half_beta * dz)
        kq = kE * q
        F = f_inf - kq
        g = dz * F - dC
        if g == 0.0:
            return dz, q * q
        if g > 0.0:
            hi = dz
        else:
            lo = dz
        slope = F + dz * kq * half_beta
        new = dz - g / slope
        if slope > 0.0 and lo <= new <= hi:
            step = new - dz
            if abs(step) <= _NEWTON_RTOL * new:
                # Quadratic convergence: the error of `new` is O(step^2), below round-off;
                # exp(-b new) = q exp(-b step) to the same order.
                q *= 1.0 - half_beta * step
                return new, q * q
        else:
            new = 0.5 * (lo + hi)
            if hi - lo <= _BISECTION_RTOL * new:
                break
        dz = new
    return dz, math.exp(-2.0 * half_beta * dz)


@njit(**_JIT)
def internal_stress_update(s_tilde, delta_s_iso, h):
    r"""One step of the stress-like internal variable by the midpoint rule (Eq. 5.31).

    Parameters
    ----------
    s_tilde : float
        A component of :math:`\tilde{\mathbf S}^i_{j,n}`.
    delta_s_iso : float
        The same component of :math:`\mathbf S^e_{\mathrm{iso},j,n+1}
        - \mathbf S^e_{\mathrm{iso},j,n}`.
    h : float
        :math:`\Delta z / 2\gamma_j`.

    Returns
    -------
    float
        The component of :math:`\tilde{\mathbf S}^i_{j,n+1}`.

    Notes
    -----
    The midpoint discretisation (5.32) of the rate equation (5.22),
    :math:`\tilde S_{n+1} - \tilde S_n + \frac{\Delta z}{\gamma_j}
    \frac{\tilde S_n + \tilde S_{n+1}}{2} = \Delta S^e_\mathrm{iso}`, solved for
    :math:`\tilde S_{n+1}`:

    .. math:: \tilde S_{n+1} = \frac{(1 - h)\tilde S_n + \Delta S^e_\mathrm{iso}}{1 + h}
              \qquad (5.31)
    """
    return ((1.0 - h) * s_tilde + delta_s_iso) / (1.0 + h)


@njit(**_JIT)
def _tanh(x):
    # tanh(x) for x > 0 from one exp (libm tanh is several times slower); its series
    # below 0.05, where 1 - exp(-2x) would lose digits. Relative error < 2e-15.
    if x < 0.05:
        x2 = x * x
        return x * (
            1.0
            + x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 + x2 * (-17.0 / 315.0 + x2 * (62.0 / 2835.0))))
        )
    u = math.exp(-2.0 * x)
    return (1.0 - u) / (1.0 + u)


@njit(**_JIT)
def _integrate(
    lam3,
    mu,
    alpha,
    branch_mu,
    branch_alpha,
    gamma,
    c,
    s,
    beta_c,
    beta_s,
    m,
    p,
    damage,
    s0_elastic,
    out,
    history,
    record,
):
    M = mu.shape[0]
    N = branch_mu.shape[0]
    P = branch_mu.shape[1]

    # Constants: mu_ij (alpha_ij - 2) of the tangent C-bar (5.39), 1/(2 mu_j) (5.24),
    # 1/(2 gamma_j) of the midpoint rule (5.31).
    mu_am2 = np.empty((N, P))
    inv_2mu = np.empty(N)
    inv_2gamma = np.empty(N)
    # State per branch: S-tilde (11, 33) and S_iso,j of the previous step (11, 33).
    st11 = np.empty(N)
    st33 = np.empty(N)
    si11_old = np.empty(N)
    si33_old = np.empty(N)
    for j in range(N):
        two_mu_j = 0.0
        sum_mu = 0.0
        for i in range(P):
            mu_am2[j, i] = branch_mu[j, i] * (branch_alpha[j, i] - 2.0)
            two_mu_j += branch_mu[j, i] * branch_alpha[j, i]
            sum_mu += branch_mu[j, i]
        inv_2mu[j] = 1.0 / two_mu_j
        inv_2gamma[j] = 0.5 / gamma[j]
        # S_iso,j(I) = sum_i mu_ij in both components (5.39 at lambda = 1).
        si11_old[j] = sum_mu
        si33_old[j] = sum_mu
        st11[j] = sum_mu if s0_elastic else 0.0
        st33[j] = st11[j]
    half_beta = 0.5 * beta_c
    inv_m = 1.0 / m

    # Virgin state at lambda_3 = 1: z = z_ref = 0, f_inf = c, phi_max = sqrt(3).
    # E = exp(-beta_c (z - z_ref)) is carried along rather than recomputed (one exp less
    # per step); it restarts at 1 at every reversal.
    lam_old = 1.0
    inv_lam_old = 1.0
    z = 0.0
    z_ref = 0.0
    f_inf = c
    E = 1.0
    negligible = _TRANSIENT_NEGLIGIBLE * min(f_inf, 1.0)
    phi_max = math.sqrt(3.0)
    last_sign = 0.0

    for n in range(lam3.shape[0]):
        lam = lam3[n]
        lam2 = lam * lam
        inv_lam = 1.0 / lam
        inv_lam2 = inv_lam * inv_lam

        # Kinematics: phi (5.37) and |C_n+1 - C_n| (5.38); lambda_1 = lambda_3^-1/2 (5.35).
        phi = math.sqrt(lam2 * lam2 + 2.0 * inv_lam2)
        d11 = inv_lam - inv_lam_old
        d33 = lam2 - lam_old * lam_old
        dC = math.sqrt(2.0 * d11 * d11 + d33 * d33)

        dz = 0.0
        if dC > 0.0:
            # Reversal of phi (5.34), judged against the last nonzero increment so that a
            # hold does not hide it. sign(phi_n+1 - phi_n) from the factorisation
            # phi'^2 - phi^2 = (l' - l)(l' + l)(l'^2 + l^2 - 2/(l' l)^2), times (l' l)^2 > 0
            # and without the positive (l' + l); it stays exact near l = 1.
            prod2 = (lam * lam_old) ** 2
            dphi = (lam - lam_old) * (prod2 * (lam2 + lam_old * lam_old) - 2.0)
            sign = 1.0 if dphi > 0.0 else (-1.0 if dphi < 0.0 else 0.0)
            if sign * last_sign < 0.0:
                z_ref = z
                f_inf = c / (s - (s - 1.0) * math.exp(-beta_s * z_ref))
                E = 1.0
                negligible = _TRANSIENT_NEGLIGIBLE * min(f_inf, 1.0)
            if sign != 0.0:
                last_sign = sign
            kE = (f_inf - 1.0) * E
            if abs(kE) <= negligible:
                # f = f_inf to round-off: Eq. 5.33 is linear. E only decreases from here.
                dz = dC / f_inf
            else:
                dz, decay = solve_intrinsic_time_increment(dC, kE, f_inf, half_beta)
                E *= decay
        z += dz

        # Damage (5.13, 5.15): D = 0 while phi = phi_max.
        if phi > phi_max:
            phi_max = phi
        D = 0.0
        if damage and phi < phi_max:
            D = math.exp(p * math.log(_tanh((phi_max - phi) * inv_m)))

        # Elastic branch (5.39): S11 = lam sum mu lam^(-alpha/2), S33 = sum mu lam^alpha / lam^2.
        L = math.log(lam)
        b11 = 0.0
        b33 = 0.0
        for k in range(M):
            r = math.exp(-0.5 * alpha[k] * L)
            b11 += mu[k] * r
            b33 += mu[k] / (r * r)
        b11 *= lam
        b33 *= inv_lam2

        # Endochronic branches: S_iso,j and C-bar_j (5.39), S-tilde by the midpoint rule
        # (5.31), inelastic stress (5.29).
        for j in range(N):
            a11 = 0.0
            a33 = 0.0
            c11 = 0.0
            c33 = 0.0
            for i in range(P):
                r = math.exp(-0.5 * branch_alpha[j, i] * L)  # lam^(-alpha/2)
                t = 1.0 / (r * r)  # lam^alpha
                a11 += branch_mu[j, i] * r
                a33 += branch_mu[j, i] * t
                c11 += mu_am2[j, i] * r
                c33 += mu_am2[j, i] * t
            si11 = lam * a11
            si33 = inv_lam2 * a33
            cb11 = lam2 * c11
            cb33 = inv_lam2 * inv_lam2 * c33
            h = dz * inv_2gamma[j]
            st11[j] = internal_stress_update(st11[j], si11 - si11_old[j], h)
            st33[j] = internal_stress_update(st33[j], si33 - si33_old[j], h)
            si11_old[j] = si11
            si33_old[j] = si33
            b11 += si11 - inv_2mu[j] * cb11 * (si11 - st11[j])
            b33 += si33 - inv_2mu[j] * cb33 * (si33 - st33[j])

        # p_o = b11 / lam from S11 = 0 (5.40); sigma = -lam S33 with S33 = b33 - p_o / lam^2.
        out[n] = (1.0 - D) * (b11 * inv_lam2 - lam * b33)

        if record:
            history[0, n] = D
            history[1, n] = z
            history[2, n] = z_ref
            history[3, n] = f_inf - (f_inf - 1.0) * math.exp(-beta_c * (z - z_ref))
            history[4, n] = phi
            history[5, n] = phi_max
        lam_old = lam
        inv_lam_old = inv_lam


@njit(**_JIT)
def uniaxial_stress(
    lam3,
    mu,
    alpha,
    branch_mu,
    branch_alpha,
    gamma,
    c,
    s,
    beta_c,
    beta_s,
    m,
    p,
    damage,
    s0_elastic,
    out,
):
    r"""Nominal stress along a uniaxial stretch path (thesis Ch. 5.3–5.4.1), in place.

    Parameters
    ----------
    lam3 : (n,) float64 ndarray
        Axial stretches :math:`\lambda_{3,n} = 1 - \varepsilon_n > 0`. The material starts
        virgin at :math:`\lambda_3 = 1`; the first increment runs from 1 to ``lam3[0]``.
    mu, alpha : (M,) float64 ndarray
        Elastic Ogden branch.
    branch_mu, branch_alpha : (N, P) float64 ndarray
        Endochronic branches (N may be 0).
    gamma : (N,) float64 ndarray
        Memory-kernel parameters.
    c, s, beta_c, beta_s, m, p : float
        Scale function (5.27) and damage (5.13) parameters.
    damage : bool
        Apply the damage factor (1 - D).
    s0_elastic : bool
        Start from :math:`\tilde{\mathbf S}_j(0) = \mathbf S^e_{\mathrm{iso},j}(\mathbf I)`
        (:math:`\zeta_j(0) = 0`) in place of :math:`\tilde{\mathbf S}_j(0) = \mathbf 0`.
    out : (n,) float64 ndarray
        Receives the nominal stress :math:`\sigma_n = -\lambda_{3,n} S_{33,n}`, MPa,
        compression positive.

    Notes
    -----
    The equations are those of :func:`mechanics.simulate_uniaxial`, which validates the
    input and calls this kernel; a calibration may call it directly with
    ``uniaxial_stress(lam3, *params.kernel_arguments(), params.damage, False, out)``
    and reuse ``lam3`` and ``out``. Inputs are not checked here.
    """
    _integrate(
        lam3,
        mu,
        alpha,
        branch_mu,
        branch_alpha,
        gamma,
        c,
        s,
        beta_c,
        beta_s,
        m,
        p,
        damage,
        s0_elastic,
        out,
        np.empty((0, 0)),
        False,
    )


@njit(**_JIT)
def uniaxial_history(
    lam3,
    mu,
    alpha,
    branch_mu,
    branch_alpha,
    gamma,
    c,
    s,
    beta_c,
    beta_s,
    m,
    p,
    damage,
    s0_elastic,
    out,
    history,
):
    """As :func:`uniaxial_stress`, also filling ``history`` ((6, n) float64, rows
    ``HISTORY_ROWS``) with D, z, z_ref, f(z), phi and phi_max after each step."""
    _integrate(
        lam3,
        mu,
        alpha,
        branch_mu,
        branch_alpha,
        gamma,
        c,
        s,
        beta_c,
        beta_s,
        m,
        p,
        damage,
        s0_elastic,
        out,
        history,
        True,
    )
