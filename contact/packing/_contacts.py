r"""Contact detection, contact-law evaluation and the nonlocal triplets (Eqs 1.1-1.5, 2.16-2.37).

A contact *c* joins particle ``i[c]`` to a particle ``j[c]`` or to a wall ``wall[c]``.  Its unit
normal ``n[c]`` points from the centre of ``i`` towards the contact; the approach
:math:`\gamma_c` is the overlap of the undeformed bodies (for a wall, the wall displacement
:math:`\delta`).  Seen from a body *k*, the normal towards the contact is
:math:`n^k_c = s\,n_c` with :math:`s = +1` for ``k = i`` and :math:`-1` for ``k = j``.

A rigid flat wall is the symmetry plane of two equal spheres: its contact has
:math:`E^* = E/(1-\nu^2)` and :math:`\mathbb{A}_k = R^{1-2k}` (the other body has
:math:`E, R = \infty`), and only the particle's own other forces give a nonlocal displacement.
This is the two-particle contact with :math:`\gamma = 2\delta` (DESIGN.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from contact.curvature import (
    contact_force,
    contact_radius,
    curvature_coefficients,
    four_term_contact,
)
from contact.hertz import effective_modulus
from contact.impingement import is_impinged
from contact.nonlocal_contact import nonlocal_compliance
from contact.radius_correction import local_radial_compliance, nonlocal_radial_compliance

from ._model import CylindricalDie, Plane, Spheres

__all__ = [
    "Contacts",
    "Triplets",
    "compliance_and_slope",
    "detect_contacts",
    "effective_radius",
    "evaluate_law",
    "impinged_pairs",
    "law_at",
    "nonlocal_sum",
    "refresh_geometry",
    "triplets",
]

PLANE, CYLINDER, PAIR = 0, 1, 2


@dataclass
class Contacts:
    r"""Candidate contacts of one configuration (see the module docstring for the conventions).

    Attributes
    ----------
    i, j, wall, kind : (C,) int ndarrays
        First particle; second particle or -1; wall index or -1; PLANE, CYLINDER or PAIR.
    n : (C, 3) float ndarray
        Unit normal from ``i`` towards the contact.
    d : (C,) float ndarray
        Length that turns the normal: centre distance (pair), radial distance (die), inf (plane).
    gamma : (C,) float ndarray
        Approach, mm (wall contacts: the wall displacement :math:`\delta`).
    E_star : (C,) float ndarray
        Effective modulus, MPa (Eq. 2.27).
    coeffs : (C, n) float ndarray
        Curvature sums :math:`\mathbb{A}, \mathbb{B}, \dots` (Eq. 2.21).
    """

    i: NDArray
    j: NDArray
    wall: NDArray
    kind: NDArray
    n: NDArray
    d: NDArray
    gamma: NDArray
    E_star: NDArray
    coeffs: NDArray

    def __len__(self) -> int:
        return self.i.shape[0]

    @property
    def key(self) -> NDArray:
        """Integer identifying each contact across re-detections (:func:`contact_key`)."""
        return contact_key(self.i, np.where(self.j >= 0, self.j, -1 - self.wall))


def contact_key(i: NDArray, other: NDArray) -> NDArray:
    """Key of the contact of particle ``i`` with particle ``other`` or wall ``-1 - other``."""
    return np.asarray(i, np.int64) * (1 << 32) + (np.asarray(other, np.int64) + (1 << 31))


def lookup(keys: NDArray, values: NDArray, wanted: NDArray) -> NDArray:
    """``values`` at ``wanted`` keys, given ``keys`` sorted; 0 for keys not present."""
    if keys.size == 0:
        return np.zeros(np.shape(wanted))
    pos = np.clip(np.searchsorted(keys, wanted), 0, keys.size - 1)
    return np.where(keys[pos] == wanted, values[pos], 0.0)


def candidate_pairs(x: NDArray, R: NDArray, gap: float) -> tuple[NDArray, NDArray]:
    """Pairs ``i < j`` of spheres (centres ``x``, radii ``R``) closer than ``R_i + R_j + gap``.

    ``scipy.spatial.cKDTree`` finds the pairs within the reach of the two largest spheres; a
    compiled loop keeps those within their own (far cheaper than the same filter in NumPy,
    which costs as much as the query).  The contact candidates of the solver and the Verlet
    list of FIRE (:mod:`._jamming`).
    """
    pairs = cKDTree(x).query_pairs(2.0 * R.max() + gap, output_type="ndarray")
    if pairs.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    i, j = pairs[:, 0], pairs[:, 1]
    keep = _within(x, R, i, j, gap)
    return i[keep], j[keep]


@numba.njit(cache=True)
def _within(x, R, i, j, gap):
    """Pairs ``i[m]``, ``j[m]`` closer than ``R_i + R_j + gap``."""
    keep = np.empty(i.shape[0], np.bool_)
    for m in range(i.shape[0]):
        a, b = i[m], j[m]
        s2 = 0.0
        for c in range(3):
            d = x[b, c] - x[a, c]
            s2 += d * d
        reach = R[a] + R[b] + gap
        keep[m] = s2 < reach * reach
    return keep


def detect_contacts(
    spheres: Spheres, walls: list, terms: int, margin: float = 0.0, pairs=None
) -> Contacts:
    """Candidate contacts: bodies closer than ``margin`` (mm), found with ``cKDTree``.

    Parameters
    ----------
    spheres : Spheres
    walls : list of Plane or CylindricalDie
    terms : int
        Curvature-correction terms of the law.
    margin : float
        Gap below which a pair is kept as a candidate, mm.
    pairs : tuple of two (P,) int ndarrays, optional
        Reuse this candidate list of particle pairs rather than search anew.

    Returns
    -------
    Contacts
    """
    x, R = spheres.position, spheres.radius
    i_p, j_p = candidate_pairs(x, R, margin) if pairs is None else pairs
    parts = [(i_p, j_p, -np.ones_like(i_p), np.full(i_p.shape, PAIR))]
    for w, wall in enumerate(walls):
        if isinstance(wall, Plane):
            near = np.flatnonzero((x - wall.point) @ wall.normal < R + margin)
            kind = PLANE
        elif isinstance(wall, CylindricalDie):
            r = np.linalg.norm(x[:, :2] - wall.centre, axis=1)
            near = np.flatnonzero(R + r > wall.radius - margin)
            kind = CYLINDER
        else:
            raise TypeError(f"unknown wall type {type(wall).__name__}")
        parts.append(
            (near, -np.ones_like(near), np.full(near.shape, w), np.full(near.shape, kind))
        )
    i, j, wall_idx, kind = (np.concatenate(p) for p in zip(*parts, strict=True))
    i, j, wall_idx, kind = (a.astype(np.int64) for a in (i, j, wall_idx, kind))
    E, nu = spheres.E, spheres.nu
    is_pair = j >= 0
    jj = np.where(is_pair, j, 0)
    E_star = np.where(
        is_pair,
        effective_modulus(E[i], nu[i], E[jj], nu[jj]),
        effective_modulus(E[i], nu[i], np.inf, 0.0),
    )
    R2 = np.where(is_pair, R[jj], np.inf)
    C = i.shape[0]
    contacts = Contacts(
        i=i,
        j=j,
        wall=wall_idx,
        kind=kind,
        n=np.zeros((C, 3)),
        d=np.zeros(C),
        gamma=np.zeros(C),
        E_star=E_star,
        coeffs=curvature_coefficients(R[i], R2, terms).reshape(-1, terms),
    )
    refresh_geometry(contacts, x, R, walls)
    return contacts


def refresh_geometry(contacts: Contacts, x: NDArray, R: NDArray, walls: list) -> None:
    """Normals, turning lengths and approaches of ``contacts`` at centres ``x``, in place.

    The contacts stay those of the structure given (a fixed candidate list whose approaches
    change as the particles move, e.g. in the damped dynamics of the solver).
    """
    W = len(walls)
    points, normals = np.zeros((W, 3)), np.zeros((W, 3))
    centres, radii = np.zeros((W, 2)), np.zeros(W)
    for w, wall in enumerate(walls):
        if isinstance(wall, Plane):
            points[w], normals[w] = wall.point, wall.normal
        else:
            centres[w], radii[w] = wall.centre, wall.radius
    _geometry(
        np.ascontiguousarray(x, dtype=float),
        R,
        contacts.i,
        contacts.j,
        contacts.wall,
        contacts.kind,
        points,
        normals,
        centres,
        radii,
        contacts.n,
        contacts.d,
        contacts.gamma,
    )


@numba.njit(cache=True)
def _geometry(x, R, i, j, wall, kind, points, normals, centres, radii, n, d, gamma):
    """Kernel of :func:`refresh_geometry` (the conventions of the module docstring)."""
    for c in range(i.shape[0]):
        a = i[c]
        if kind[c] == PAIR:
            b = j[c]
            v0, v1, v2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
            dist = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            n[c, 0], n[c, 1], n[c, 2] = v0 / dist, v1 / dist, v2 / dist
            d[c] = dist
            gamma[c] = R[a] + R[b] - dist
        elif kind[c] == PLANE:
            w = wall[c]
            dist = 0.0
            for k in range(3):
                dist += (x[a, k] - points[w, k]) * normals[w, k]
                n[c, k] = -normals[w, k]
            d[c] = np.inf
            gamma[c] = R[a] - dist
        else:
            w = wall[c]
            r0, r1 = x[a, 0] - centres[w, 0], x[a, 1] - centres[w, 1]
            r = np.sqrt(r0 * r0 + r1 * r1)
            q = max(r, 1e-300)
            n[c, 0], n[c, 1], n[c, 2] = r0 / q, r1 / q, 0.0
            d[c] = r
            gamma[c] = R[a] + r - radii[w]


def evaluate_law(gamma_eff: NDArray, contacts: Contacts) -> tuple[NDArray, NDArray, NDArray]:
    r"""Radius, force and stiffness of the *n*-term law at :math:`\gamma + \gamma_\mathrm{NL}`.

    Parameters
    ----------
    gamma_eff : (C,) ndarray
        :math:`\gamma + \gamma_\mathrm{NL}`, mm; values <= 0 give no contact.
    contacts : Contacts

    Returns
    -------
    a, P, k : (C,) ndarrays
        Contact radius (mm), force (N) and :math:`\mathrm{d}P/\mathrm{d}\gamma` (N/mm).

    Notes
    -----
    With :math:`\gamma+\gamma_\mathrm{NL} = \sum_k \mathbb{A}_k a^{2k}/(2k-1)` and
    :math:`P = 4E^*\sum_k k\mathbb{A}_k a^{2k+1}/((2k-1)(2k+1))` (Eqs 2.25-2.35),

    .. math:: \frac{\mathrm{d}P}{\mathrm{d}\gamma} =
              \frac{4E^*\sum_k k\mathbb{A}_k a^{2k}/(2k-1)}{\sum_k 2k\mathbb{A}_k a^{2k-1}/(2k-1)}
              = 2E^*a

    for every *n*, the classical stiffness of a frictionless axisymmetric contact.  Four terms
    are evaluated by the compiled :func:`contact.curvature.four_term_contact` (the same root,
    to round-off, faster than the radicals).
    """
    return law_at(gamma_eff, contacts.coeffs, contacts.E_star)


def law_at(gamma_eff: NDArray, coeffs: NDArray, E_star: NDArray):
    """:func:`evaluate_law` for curvature sums ``coeffs`` (C, n) and moduli ``E_star`` (C,)."""
    if coeffs.shape[1] == 4:
        a, P = four_term_contact(gamma_eff, *coeffs.T, E_star)
        return a, P, 2.0 * E_star * a
    a = contact_radius(gamma_eff, coeffs)
    P = contact_force(a, coeffs, E_star)
    return a, P, 2.0 * E_star * a


@dataclass
class Triplets:
    r"""Ordered pairs of contacts (c, o) on one particle *k* (Eqs 1.4, 2.6, 2.17).

    Attributes
    ----------
    c, o, k : (T,) int ndarrays
        Considered contact, other contact and the particle they share.
    sc, so : (T,) float ndarrays
        Signs that turn ``n[c]``, ``n[o]`` into the normals seen from *k*.
    cos_theta : (T,) float ndarray
        :math:`\cos\theta` of the angle between the two normals at *k*.
    """

    c: NDArray
    o: NDArray
    k: NDArray
    sc: NDArray
    so: NDArray
    cos_theta: NDArray


def triplets(contacts: Contacts, active: NDArray | None = None) -> Triplets:
    """All ordered pairs of distinct contacts sharing a particle.

    Parameters
    ----------
    contacts : Contacts
    active : (C,) bool ndarray, optional
        Restrict to these contacts.

    Returns
    -------
    Triplets
    """
    C = len(contacts)
    idx = np.arange(C) if active is None else np.flatnonzero(active)
    is_pair = contacts.j[idx] >= 0
    ends_c = np.concatenate([idx, idx[is_pair]])
    ends_k = np.concatenate([contacts.i[idx], contacts.j[idx][is_pair]])
    ends_s = np.concatenate([np.ones(idx.size), -np.ones(int(is_pair.sum()))])
    order = np.argsort(ends_k, kind="stable")
    ends_c, ends_k, ends_s = ends_c[order], ends_k[order], ends_s[order]
    if ends_k.size == 0:
        empty = np.zeros(0, np.int64)
        return Triplets(empty, empty, empty, np.zeros(0), np.zeros(0), np.zeros(0))
    start = np.flatnonzero(np.r_[True, ends_k[1:] != ends_k[:-1]])
    size = np.diff(np.r_[start, ends_k.size])
    group_size = np.repeat(size, size)
    group_start = np.repeat(start, size)
    first = np.repeat(np.arange(ends_k.size), group_size)
    offset = np.arange(first.size) - np.repeat(np.cumsum(group_size) - group_size, group_size)
    second = np.repeat(group_start, group_size) + offset
    keep = first != second
    first, second = first[keep], second[keep]
    c, o = ends_c[first], ends_c[second]
    sc, so = ends_s[first], ends_s[second]
    cos_theta = np.einsum("ij,ij->i", contacts.n[c], contacts.n[o]) * sc * so
    return Triplets(c, o, ends_k[first], sc, so, np.clip(cos_theta, -1.0, 1.0))


def nonlocal_sum(
    contacts: Contacts, P: NDArray, spheres: Spheres, which: NDArray | None = None
) -> NDArray:
    r""":math:`\gamma_{\mathrm{NL},c} = \sum_o P_o/n^\mathrm{NL}(\theta_{co})` over the
    triplets of ``contacts`` (Eqs 1.4, 2.17-2.18), without building them.

    The same sum as ``bincount(t.c, compliance * P[t.o])`` over :func:`triplets` with
    :func:`compliance_and_slope`, by a compiled loop over the contacts of each particle: the
    damped nonlocal dynamics of the solver evaluates it every few FIRE steps.  Only the
    contacts ``which`` (indices; default all) are summed, the others are 0.
    """
    out = np.zeros(len(contacts))
    _nonlocal_sum(
        contacts.i,
        contacts.j,
        np.ascontiguousarray(contacts.n),
        np.asarray(P, dtype=float),
        spheres.E,
        spheres.nu,
        spheres.radius,
        np.arange(len(contacts)) if which is None else np.asarray(which, np.int64),
        out,
    )
    return out


@numba.njit(cache=True, parallel=True)
def _nonlocal_sum(i, j, n, P, E, nu, R, which, out):
    """Kernel of :func:`nonlocal_sum`: the loaded contacts listed per particle, then the sums
    of the contacts ``which`` in parallel (each by one thread, in a fixed order: the result
    does not depend on the number of threads)."""
    N, C = R.shape[0], i.shape[0]
    # the loaded contacts of every particle (the others add nothing to the sums)
    start = np.zeros(N + 1, np.int64)
    for c in range(C):
        if P[c] != 0.0:
            start[i[c] + 1] += 1
            if j[c] >= 0:
                start[j[c] + 1] += 1
    for k in range(N):
        start[k + 1] += start[k]
    fill = start[:-1].copy()
    member = np.empty(start[N], np.int64)
    sign = np.empty(start[N])
    for c in range(C):
        if P[c] == 0.0:
            continue
        member[fill[i[c]]], sign[fill[i[c]]] = c, 1.0
        fill[i[c]] += 1
        if j[c] >= 0:
            member[fill[j[c]]], sign[fill[j[c]]] = c, -1.0
            fill[j[c]] += 1
    for w in numba.prange(which.shape[0]):
        c = which[w]
        total = 0.0
        for end in range(2):
            k = i[c] if end == 0 else j[c]
            if k < 0:
                continue
            sc = 1.0 if end == 0 else -1.0
            pref = (1.0 + nu[k]) / (4.0 * np.pi * R[k] * E[k])
            for m in range(start[k], start[k + 1]):
                o = member[m]
                if o == c:
                    continue
                q = sc * sign[m] * (n[c, 0] * n[o, 0] + n[c, 1] * n[o, 1] + n[c, 2] * n[o, 2])
                q = min(1.0, max(-1.0, q))
                s = np.sqrt(max(0.5 * (1.0 - q), 1e-12))
                bracket = (
                    -2.0 * (1.0 - nu[k]) / s - 2.0 * (1.0 - 2.0 * nu[k]) + (7.0 - 8.0 * nu[k]) * s
                )
                total += pref * bracket * P[o]
        out[c] = total


def compliance_and_slope(
    cos_theta: NDArray, E: NDArray, nu: NDArray, R: NDArray
) -> tuple[NDArray, NDArray]:
    r"""Nonlocal compliance :math:`1/n^\mathrm{NL}` (Eq. 2.18) and its slope in :math:`\cos\theta`.

    Notes
    -----
    With :math:`s = \sin(\theta/2) = \sqrt{(1-\cos\theta)/2}` and
    :math:`g(s) = -2(1-\nu)/s - 2(1-2\nu) + (7-8\nu)s`,
    :math:`1/n^\mathrm{NL} = (1+\nu)g/(4\pi RE)`, so

    .. math:: \frac{\mathrm{d}(1/n^\mathrm{NL})}{\mathrm{d}\cos\theta}
              = -\frac{1+\nu}{4\pi RE}\left[\frac{2(1-\nu)}{s^2} + 7 - 8\nu\right]\frac{1}{4s}
    """
    s = np.sqrt(np.maximum(0.5 * (1.0 - cos_theta), 1e-12))
    theta = 2.0 * np.arcsin(np.minimum(s, 1.0))
    value = nonlocal_compliance(theta, E, nu, R)
    pref = (1.0 + nu) / (4.0 * np.pi * R * E)
    slope = -pref * (2.0 * (1.0 - nu) / s**2 + 7.0 - 8.0 * nu) / (4.0 * s)
    return value, slope


def effective_radius(
    a: NDArray, P: NDArray, gamma: NDArray, contacts: Contacts, spheres: Spheres
) -> NDArray:
    r"""Effective contact radius :math:`a'` of every contact (Eq. 2.6).

    Parameters
    ----------
    a, P, gamma : (C,) ndarrays
        Reference radius (mm), force (N) and approach (mm) of each contact.
    contacts : Contacts
    spheres : Spheres

    Returns
    -------
    a_prime : (C,) ndarray
        mm; ``a`` where ``a = 0``; ``nan`` where :math:`a > R` leaves Eq. 2.7 undefined.

    Notes
    -----
    .. math:: a'_{ij} = a_{ij} + \frac12\Big[\frac{P_{ij}}{m^\mathrm{L}_{ij}}
              + \sum_{h} \frac{P_{ih}}{m^\mathrm{NL}_{jih}}
              + \sum_{k} \frac{P_{jk}}{m^\mathrm{NL}_{ijk}}\Big]

    with :math:`1/m^\mathrm{L}` of Eq. 2.7 and the closed form of Eq. 2.14 for
    :math:`1/m^\mathrm{NL}`.  A rigid wall contributes nothing; its contact moves with the
    particle alone, which in the mirrored two-particle picture doubles the particle's terms and
    cancels the factor 1/2.
    """
    E, nu, R = spheres.E, spheres.nu, spheres.radius
    i, j = contacts.i, contacts.j
    pair = j >= 0
    jj = np.where(pair, j, i)
    on = a > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        ai = np.where(on, a, R[i])
        aj = np.where(on, a, R[jj])
        local = local_radial_compliance(ai, E[i], nu[i], R[i]) + np.where(
            pair, local_radial_compliance(aj, E[jj], nu[jj], R[jj]), 0.0
        )
        total = P * local
        t = triplets(contacts, P > 0)
        theta = np.arccos(t.cos_theta)
        k = t.k
        m_nl = nonlocal_radial_compliance(theta, a[t.c], E[k], nu[k], R[k])
        total = total + np.bincount(t.c, m_nl * P[t.o], minlength=a.size)
    weight = np.where(pair, 0.5, 1.0)
    return np.where(on, a + weight * total, 0.0)


def impinged_pairs(
    a_prime: NDArray, P: NDArray, contacts: Contacts, spheres: Spheres
) -> tuple[NDArray, NDArray]:
    r"""Pairs of loaded contacts on one particle whose contact discs touch (Eq. 2.37).

    Parameters
    ----------
    a_prime : (C,) ndarray
        Contact radii (effective or reference), mm.
    P : (C,) ndarray
        Contact forces, N; only contacts with :math:`P > 0` are checked.
    contacts : Contacts
    spheres : Spheres

    Returns
    -------
    c, o : (M,) int ndarrays
        Impinged pairs, each once (``c < o``).

    Notes
    -----
    :math:`\theta_{co} \le \tan^{-1}(a'_c/(R-\gamma_c/2)) + \tan^{-1}(a'_o/(R-\gamma_o/2))`;
    a wall contact enters with its two-particle equivalent :math:`\gamma = 2\delta`.
    """
    t = triplets(contacts, P > 0)
    once = t.c < t.o
    c, o, k = t.c[once], t.o[once], t.k[once]
    g = np.where(contacts.j >= 0, contacts.gamma, 2.0 * contacts.gamma)
    hit = is_impinged(
        np.arccos(t.cos_theta[once]), a_prime[c], g[c], a_prime[o], g[o], spheres.radius[k]
    )
    return c[hit], o[hit]
