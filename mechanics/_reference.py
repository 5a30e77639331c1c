r"""Plain-Python reference implementation of the uniaxial model (thesis Ch. 5.3–5.4.1).

A scalar loop with :mod:`math` that writes every equation as printed (each power of
:math:`\lambda_3` by its own ``**``, Newton's method for Eq. 5.33 evaluated literally from
:math:`\Delta z_0 = |\Delta\bar{\mathbf C}|/f(z_n)`, the saturation value of Eq. 5.27 recomputed
at every step). It shares no code with the numba kernel and exists to check it (tests) and
to time it (benchmark); use :func:`mechanics.simulate_uniaxial` for work.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from mechanics._parameters import EndochronicParameters


def _scale_function(z: float, z_ref: float, c: float, s: float, beta_c: float, beta_s: float):
    f_inf = c / (s - (s - 1.0) * math.exp(-beta_s * z_ref))
    return f_inf - (f_inf - 1.0) * math.exp(-beta_c * (z - z_ref))


def _intrinsic_time_increment(dC, z, z_ref, c, s, beta_c, beta_s):
    """Eq. 5.33 by safeguarded Newton iteration, as printed."""
    if dC == 0.0:
        return 0.0
    f_inf = c / (s - (s - 1.0) * math.exp(-beta_s * z_ref))
    lo, hi = dC / max(f_inf, 1.0), dC / min(f_inf, 1.0)
    dz = dC / _scale_function(z, z_ref, c, s, beta_c, beta_s)
    for _ in range(200):
        expo = math.exp(-beta_c * (z + dz / 2.0 - z_ref))
        g = dz * (f_inf - (f_inf - 1.0) * expo) - dC
        if g == 0.0:
            return dz
        if g > 0.0:
            hi = dz
        else:
            lo = dz
        dg = (f_inf - (f_inf - 1.0) * expo) + dz * (f_inf - 1.0) * expo * beta_c / 2.0
        new = dz - g / dg
        if not (dg > 0.0 and lo <= new <= hi):
            new = (lo + hi) / 2.0
        if abs(new - dz) <= 1e-15 * new:
            return new
        dz = new
    return dz


def reference_history(
    params: EndochronicParameters, lam3: Sequence[float], s0_elastic: bool = False
) -> dict[str, list[float]]:
    r"""Stress and internal variables along a stretch path, plain Python.

    Parameters
    ----------
    params : EndochronicParameters
    lam3 : sequence of float
        Axial stretches :math:`\lambda_3 = 1 - \varepsilon`; the material starts virgin at 1.
    s0_elastic : bool
        :math:`\tilde{\mathbf S}_j(0) = \mathbf S^e_{\mathrm{iso},j}(\mathbf I)` in place of 0.

    Returns
    -------
    dict of str to list of float
        ``stress`` (nominal, MPa, compression positive), ``damage``, ``z``, ``z_ref``,
        ``f``, ``phi``, ``phi_max`` after each step.
    """
    mu, alpha, N = params.mu, params.alpha, params.N
    bmu, balpha, gamma = params.branch_mu, params.branch_alpha, params.gamma
    c, s, beta_c, beta_s = params.c, params.s, params.beta_c, params.beta_s
    mu_j = params.branch_moduli  # (5.24)

    def ogden(weights, alphas, lam, exponent):
        """sum_k w_k lam^exponent(alpha_k), the generic term of Eq. 5.39."""
        return sum(w * lam ** exponent(a) for w, a in zip(weights, alphas, strict=True))

    def s_iso_branch(lam: float, j: int) -> tuple[float, float]:
        return (
            ogden(bmu[j], balpha[j], lam, lambda a: 1.0 - a / 2.0),
            ogden(bmu[j], balpha[j], lam, lambda a: a - 2.0),
        )

    S_tilde = [list(s_iso_branch(1.0, j)) if s0_elastic else [0.0, 0.0] for j in range(N)]
    lam_prev, z, z_ref = 1.0, 0.0, 0.0
    phi_max = math.sqrt(3.0)
    last_dphi_sign = 0
    out: dict[str, list[float]] = {
        key: [] for key in ("stress", "damage", "z", "z_ref", "f", "phi", "phi_max")
    }
    for lam in map(float, lam3):
        phi = math.sqrt(lam**4 + 2.0 / lam**2)  # (5.37)
        dC = math.sqrt(2.0 * (1.0 / lam - 1.0 / lam_prev) ** 2 + (lam**2 - lam_prev**2) ** 2)
        if dC > 0.0:
            # (5.34) against the last nonzero increment of phi (sign by factorisation).
            dphi = (lam - lam_prev) * (lam**2 + lam_prev**2 - 2.0 / (lam * lam_prev) ** 2)
            sign = (dphi > 0.0) - (dphi < 0.0)
            if sign * last_dphi_sign < 0:
                z_ref = z
            if sign != 0:
                last_dphi_sign = sign
        dz = _intrinsic_time_increment(dC, z, z_ref, c, s, beta_c, beta_s)
        z = z + dz
        phi_max = max(phi_max, phi)  # (5.15)
        D = math.tanh((phi_max - phi) / params.m) ** params.p if params.damage else 0.0

        S11 = ogden(mu, alpha, lam, lambda a: 1.0 - a / 2.0)  # (5.39)
        S33 = ogden(mu, alpha, lam, lambda a: a - 2.0)
        for j in range(N):
            s11, s33 = s_iso_branch(lam, j)
            s11_prev, s33_prev = s_iso_branch(lam_prev, j)
            w = [m_ij * (a_ij - 2.0) for m_ij, a_ij in zip(bmu[j], balpha[j], strict=True)]
            C1111 = ogden(w, balpha[j], lam, lambda a: 2.0 - a / 2.0)
            C3333 = ogden(w, balpha[j], lam, lambda a: a - 4.0)
            h = dz / (2.0 * gamma[j])
            S_tilde[j][0] = ((1.0 - h) * S_tilde[j][0] + s11 - s11_prev) / (1.0 + h)  # (5.31)
            S_tilde[j][1] = ((1.0 - h) * S_tilde[j][1] + s33 - s33_prev) / (1.0 + h)
            S11 += s11 - C1111 * (s11 - S_tilde[j][0]) / (2.0 * mu_j[j])  # (5.29)
            S33 += s33 - C3333 * (s33 - S_tilde[j][1]) / (2.0 * mu_j[j])
        p_o = S11 / lam  # (5.40)
        S33_total = (1.0 - D) * (S33 - p_o * lam**-2)
        out["stress"].append(-lam * S33_total)
        out["damage"].append(D)
        out["z"].append(z)
        out["z_ref"].append(z_ref)
        out["f"].append(_scale_function(z, z_ref, c, s, beta_c, beta_s))
        out["phi"].append(phi)
        out["phi_max"].append(phi_max)
        lam_prev = lam
    return out


def reference_stress(
    params: EndochronicParameters, lam3: Sequence[float], s0_elastic: bool = False
) -> list[float]:
    """Nominal stress (MPa, compression positive) of :func:`reference_history`."""
    return reference_history(params, lam3, s0_elastic)["stress"]
