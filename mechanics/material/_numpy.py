r"""Plain NumPy implementation of the thesis-consistent 3D update (thesis Ch. 5.2–5.3).

The same equations as :class:`mechanics.material.EndochronicDamage` (see its Notes), written
with array operations over all points and full fourth-order tensors assembled by
``einsum`` in the reference frame (the numba kernel works point by point in the eigenbasis
of :math:`\bar{\mathbf C}` with Mandel 6 × 6 matrices). It shares no code with the kernel
and exists to check it (tests) and to time it (benchmark); use the material for work.
"""

from __future__ import annotations

import numpy as np

from mechanics._errors import MechanicsError
from mechanics.material._material import EndochronicDamage

_I = np.eye(3)
_ISYM = 0.5 * (np.einsum("ac,bd->abcd", _I, _I) + np.einsum("ad,bc->abcd", _I, _I))


def _derivative(x, mu, beta, k):
    """f^(k)(x) of f = sum_i mu_i x^beta_i, elementwise."""
    coef = np.ones_like(beta)
    for i in range(k):
        coef = coef * (beta - i)
    return np.sum(mu * coef * x[..., None] ** (beta - k), axis=-1)


def _divided_differences(c, mu, beta):
    """f(c_a), f[c_a, c_b] and f[c_a, c_k, c_b] for eigenvalues c (n, 3)."""
    f = _derivative(c, mu, beta, 0)
    ca, cb = c[:, :, None], c[:, None, :]
    close = np.abs(ca - cb) <= 1e-2 * np.maximum(ca, cb)
    m, d2 = 0.5 * (ca + cb), (0.5 * (ca - cb)) ** 2
    taylor = _derivative(m, mu, beta, 1) + d2 * (
        _derivative(m, mu, beta, 3) / 6.0
        + d2 * (_derivative(m, mu, beta, 5) / 120.0 + d2 * _derivative(m, mu, beta, 7) / 5040.0)
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        quotient = (f[:, :, None] - f[:, None, :]) / (ca - cb)
    f1 = np.where(close, taylor, quotient)
    n = c.shape[0]
    f2 = np.empty((n, 3, 3, 3))
    for a in range(3):
        for k in range(3):
            for b in range(3):
                x = np.stack([c[:, a], c[:, k], c[:, b]], axis=1)
                order = np.argsort(x, axis=1)
                idx = np.array([a, k, b])[order]
                lo, mid, hi = (idx[:, i] for i in range(3))
                rows = np.arange(n)
                clo, cmid, chi = c[rows, lo], c[rows, mid], c[rows, hi]
                with np.errstate(divide="ignore", invalid="ignore"):
                    quotient = (f1[rows, mid, hi] - f1[rows, lo, mid]) / (chi - clo)
                mean = (clo + cmid + chi) / 3.0
                dev = np.stack([clo, cmid, chi], axis=1) - mean[:, None]
                p2, p3, p4, p5 = ((dev**q).sum(axis=1) for q in (2, 3, 4, 5))
                h2, h3 = p2 / 2.0, p3 / 3.0
                h4 = (p2 * h2 + p4) / 4.0
                h5 = (p2 * h3 + p3 * h2 + p5) / 5.0
                taylor = (
                    _derivative(mean, mu, beta, 2) / 2.0
                    + _derivative(mean, mu, beta, 4) / 24.0 * h2
                    + _derivative(mean, mu, beta, 5) / 120.0 * h3
                    + _derivative(mean, mu, beta, 6) / 720.0 * h4
                    + _derivative(mean, mu, beta, 7) / 5040.0 * h5
                )
                f2[:, a, k, b] = np.where(chi - clo > 2e-2 * chi, quotient, taylor)
    return f, f1, f2


def _intrinsic_time_increment(dC, kE, f_inf, beta_c):
    """Eq. 5.33 by Newton's method on all points at once (bracketed, 60 iterations)."""
    f_inf = np.broadcast_to(f_inf, dC.shape)
    lo, hi = dC / np.maximum(f_inf, 1.0), dC / np.minimum(f_inf, 1.0)
    dz = dC / (f_inf - kE)
    slope = np.ones_like(dC)
    for _ in range(60):
        q = np.exp(-0.5 * beta_c * dz)
        g = dz * (f_inf - kE * q) - dC
        slope = f_inf - kE * q + dz * kE * q * 0.5 * beta_c
        hi = np.where(g > 0.0, dz, hi)
        lo = np.where(g <= 0.0, dz, lo)
        new = dz - g / slope
        dz = np.where((new >= lo) & (new <= hi), new, 0.5 * (lo + hi))
    q = np.exp(-0.5 * beta_c * dz)
    slope = f_inf - kE * q + dz * kE * q * 0.5 * beta_c
    return dz, slope


def _sym(v):
    """(n, 6) components 11, 22, 33, 23, 13, 12 -> (n, 3, 3)."""
    X = np.empty(v.shape[:-1] + (3, 3))
    X[..., 0, 0], X[..., 1, 1], X[..., 2, 2] = v[..., 0], v[..., 1], v[..., 2]
    X[..., 1, 2] = X[..., 2, 1] = v[..., 3]
    X[..., 0, 2] = X[..., 2, 0] = v[..., 4]
    X[..., 0, 1] = X[..., 1, 0] = v[..., 5]
    return X


def _components(X):
    return np.stack(
        [X[..., 0, 0], X[..., 1, 1], X[..., 2, 2], X[..., 1, 2], X[..., 0, 2], X[..., 0, 1]],
        axis=-1,
    )


def update_numpy(material: EndochronicDamage, F: np.ndarray, state: np.ndarray):
    """The thesis-consistent update of ``material`` (``form="consistent"``) with NumPy:
    the same inputs and outputs as :meth:`EndochronicDamage.update` with its tangent."""
    if material.form != "consistent":
        raise MechanicsError("update_numpy implements the thesis-consistent form only")
    par = material.parameters
    kappa = material.bulk_modulus
    F = np.asarray(F, dtype=float)
    new = np.array(state, dtype=float)

    # Kinematics.
    C = np.einsum("nki,nkj->nij", F, F)
    J = np.linalg.det(F)
    j23 = J ** (-2.0 / 3.0)
    Cb = j23[:, None, None] * C
    isochoric = material.damage_measure == "isochoric"
    phi = np.linalg.norm(Cb if isochoric else C, axis=(1, 2))
    dCb = Cb - _sym(state[:, 0:6])
    dC = np.linalg.norm(dCb, axis=(1, 2))

    # Intrinsic time with the reversal rule.
    z, z_ref, last = state[:, 8], state[:, 9].copy(), state[:, 10].copy()
    moving = dC > 0.0
    sign = np.sign(phi - state[:, 6])
    reversal = moving & (sign * last < 0.0)
    z_ref[reversal] = z[reversal]
    last = np.where(moving & (sign != 0.0), sign, last)
    f_inf = par.c / (par.s - (par.s - 1.0) * np.exp(-par.beta_s * z_ref))
    kE = (f_inf - 1.0) * np.exp(-par.beta_c * (z - z_ref))
    dz, slope = _intrinsic_time_increment(dC, kE, f_inf, par.beta_c)
    dz = np.where(moving, dz, 0.0)

    # Damage.
    phi_max = np.maximum(state[:, 7], phi)
    x = (phi_max - phi) / par.m
    damaged = par.damage & (phi < phi_max)
    t = np.tanh(x)
    D = np.where(damaged, t**par.p, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        dD = np.where(damaged, -par.p * t ** (par.p - 1.0) * (1.0 - t * t) / par.m, 0.0)

    # Eigenbasis of C-bar; fictitious stress A and its tangent 2 dA/dC-bar (eigenbasis).
    c, Q = np.linalg.eigh(Cb)
    mu_e, beta_e = np.array(par.mu), np.array(par.alpha) / 2.0 - 1.0
    fe, f1e, _ = _divided_differences(c, mu_e, beta_e)
    A = np.einsum("na,ab->nab", fe, _I)
    tangent = 2.0 * np.einsum("nab,abcd->nabcd", f1e, _ISYM)
    dCe = np.einsum("nia,nij,njb->nab", Q, dCb, Q)
    for j in range(par.N):
        mu_j, beta_j = np.array(par.branch_mu[j]), np.array(par.branch_alpha[j]) / 2.0 - 1.0
        inv_mu = 1.0 / par.branch_moduli[j]
        fj, f1j, f2j = _divided_differences(c, mu_j, beta_j)
        h = dz / (2.0 * par.gamma[j])
        off = 12 + 12 * j
        Sh = np.einsum("nia,na,nja->nij", Q, fj, Q)
        St_old = _sym(state[:, off : off + 6])
        St = ((1.0 - h)[:, None, None] * St_old + Sh - _sym(state[:, off + 6 : off + 12])) / (
            1.0 + h
        )[:, None, None]
        new[:, off : off + 6] = _components(St)
        new[:, off + 6 : off + 12] = _components(Sh)
        Ye = np.einsum("nia,nij,njb->nab", Q, Sh - St, Q)
        A += np.einsum("na,ab->nab", fj, _I) - inv_mu * f1j * Ye
        rh = (h / (1.0 + h))[:, None, None] * inv_mu
        tangent += 2.0 * np.einsum("nab,abcd->nabcd", f1j - rh * f1j**2, _ISYM)
        # D^2 f[Y, X]_ab = sum_k f2_akb (Y_ak X_kb + X_ak Y_kb), symmetrised over (c, d).
        D2 = np.einsum("nacb,nac,bd->nabcd", f2j, Ye, _I) + np.einsum(
            "nadb,ac,ndb->nabcd", f2j, _I, Ye
        )
        D2 = 0.5 * (D2 + np.swapaxes(D2, 3, 4))
        tangent -= 2.0 * inv_mu * D2
        W = np.einsum("nia,nij,njb->nab", Q, St_old + St, Q) / (1.0 + h)[:, None, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            coef = np.where(moving, 2.0 * inv_mu / (2.0 * par.gamma[j] * slope * dC), 0.0)
        tangent -= coef[:, None, None, None, None] * np.einsum("nab,ncd->nabcd", f1j * W, dCe)

    # Stress.
    inv_c = 1.0 / c
    trA = np.einsum("naa,na->n", A, c)
    p = kappa * (J - 1.0)
    Cbar_inv = np.einsum("na,ab->nab", inv_c, _I)
    S_iso = j23[:, None, None] * (A - (trA / 3.0)[:, None, None] * Cbar_inv)
    Cinv = j23[:, None] * inv_c
    S0 = S_iso + np.einsum("n,na,ab->nab", J * p, Cinv, _I)
    S = (1.0 - D)[:, None, None] * S0
    S_ref = np.einsum("nia,nab,njb->nij", Q, S, Q)
    P = np.einsum("nia,naj->nij", F, S_ref)

    # Tangent in the eigenbasis (full components), then dP/dF.
    Ci = np.einsum("na,ab->nab", Cinv, _I)
    Cbar = np.einsum("na,ab->nab", c, _I)
    Pmat = _ISYM[None] - np.einsum("nab,ncd->nabcd", Cbar_inv, Cbar) / 3.0
    PT = _ISYM[None] - np.einsum("nab,ncd->nabcd", Cbar, Cbar_inv) / 3.0
    odot = 0.5 * (np.einsum("nac,nbd->nabcd", Ci, Ci) + np.einsum("nad,nbc->nabcd", Ci, Ci))
    outer = np.einsum("nab,ncd->nabcd", Ci, Ci)
    iso = (j23**2)[:, None, None, None, None] * np.einsum(
        "nabef,nefgh,nghcd->nabcd", Pmat, tangent, PT
    )
    iso += (2.0 / 3.0) * trA[:, None, None, None, None] * (odot - outer / 3.0)
    iso -= (2.0 / 3.0) * (
        np.einsum("nab,ncd->nabcd", Ci, S_iso) + np.einsum("nab,ncd->nabcd", S_iso, Ci)
    )
    vol = (J * (p + J * kappa))[:, None, None, None, None] * outer - (2.0 * J * p)[
        :, None, None, None, None
    ] * odot
    if isochoric:
        dphi = j23[:, None, None] * (Cbar - (phi**2 / 3.0)[:, None, None] * Cbar_inv)
    else:
        dphi = np.einsum("na,ab->nab", c / j23[:, None], _I)
    CC = (1.0 - D)[:, None, None, None, None] * (iso + vol) - (2.0 * dD / phi)[
        :, None, None, None, None
    ] * np.einsum("nab,ncd->nabcd", S0, dphi)
    G = np.einsum("nik,nka->nia", F, Q)
    dPdF = np.einsum("nia,nJc,nkb,nLd,nacbd->niJkL", G, Q, G, Q, CC, optimize=True)
    dPdF += np.einsum("ik,nJL->niJkL", _I, S_ref)

    new[:, 0:6] = _components(Cb)
    new[:, 6], new[:, 7], new[:, 8] = phi, phi_max, z + dz
    new[:, 9], new[:, 10], new[:, 11] = z_ref, last, D
    return P, dPdF, new
