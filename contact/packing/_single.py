r"""Single-particle loading programmes of Fig. 2.6 (thesis Ch. 2.5, Figs 2.9-2.12).

One sphere at the origin between rigid frictionless walls that touch it in the undeformed state:

* ``"simple"``: plates :math:`z = \pm(R - \delta)` (Fig. 2.6a);
* ``"die"``: the plates and fixed lateral walls :math:`x = \pm R`, :math:`y = \pm R` (Fig. 2.6b);
* ``"hydrostatic"``: six plates at :math:`\pm(R - \delta)` in x, y and z (Fig. 2.6c);
* ``"die_oblique"``: the die and four fixed walls perpendicular to the y-z plane, their normals
  at 37.5° from the lateral y walls, :math:`\pm(0, \cos 37.5°, \pm\sin 37.5°)`, tangent to the
  undeformed sphere (Fig. 2.6d).

The loaded (vertical) contacts are reported as the equivalent contact of two equal spheres,
:math:`\gamma = 2\delta` (DESIGN.md).
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike

from contact import ContactError

from ._contacts import effective_radius, impinged_pairs
from ._march import march
from ._model import ContactLaw, Plane, Spheres

__all__ = ["CONFIGURATIONS", "single_particle", "single_particle_walls"]

CONFIGURATIONS = ("simple", "die", "hydrostatic", "die_oblique")
OBLIQUE_ANGLE_DEG = 37.5


def single_particle_walls(configuration: str, R: float, delta: float) -> list[Plane]:
    """Walls of a Fig. 2.6 configuration at plate displacement ``delta`` (mm).

    Parameters
    ----------
    configuration : {"simple", "die", "hydrostatic", "die_oblique"}
    R : float
        Sphere radius, mm.
    delta : float
        Displacement of each moving plate towards the centre, mm.

    Returns
    -------
    list of Plane
        Named by contact family: "vertical", "lateral_x", "lateral_y", "oblique".
    """
    if configuration not in CONFIGURATIONS:
        raise ContactError(
            f"configuration: expected one of {CONFIGURATIONS}, got {configuration!r}"
        )
    lateral = delta if configuration == "hydrostatic" else 0.0
    walls = []
    for axis, name, shift in (
        (2, "vertical", delta),
        (0, "lateral_x", lateral),
        (1, "lateral_y", lateral),
    ):
        if name != "vertical" and configuration == "simple":
            continue
        for sign in (1.0, -1.0):
            u = np.zeros(3)
            u[axis] = sign
            walls.append(Plane(point=(R - shift) * u, normal=-u, name=name))
    if configuration == "die_oblique":
        angle = np.deg2rad(OBLIQUE_ANGLE_DEG)
        for sy in (1.0, -1.0):
            for sz in (1.0, -1.0):
                u = np.array([0.0, sy * np.cos(angle), sz * np.sin(angle)])
                walls.append(Plane(point=R * u, normal=-u, name="oblique"))
    return walls


def single_particle(
    configuration: str,
    law: str,
    *,
    E: float,
    nu: float,
    R: float,
    gamma: ArrayLike,
    terms: int = 1,
    radius_correction: bool = False,
    tol: float = 1e-8,
) -> xr.Dataset:
    r"""Quasi-static compression of one elastic sphere in a Fig. 2.6 configuration.

    Parameters
    ----------
    configuration : {"simple", "die", "hydrostatic", "die_oblique"}
        Loading configuration of Fig. 2.6a-d.
    law : {"hertz", "nonlocal"}
        Hertz (Eqs 1.1-1.2) or nonlocal (Eqs 1.3-1.5, with ``terms`` curvature terms,
        Eqs 2.19-2.35).
    E, nu, R : float
        Young's modulus (MPa), Poisson's ratio and radius (mm) of the sphere.
    gamma : (M,) array_like
        Two-particle-equivalent displacements :math:`\gamma = 2\delta` of the vertical
        contacts, mm, non-decreasing from >= 0.
    terms : int
        Curvature-correction terms *n* (1 = uncorrected).
    radius_correction : bool
        Report :math:`a'` of Eq. 2.6 in place of *a*.
    tol : float
        Relative force residual required at every step.

    Returns
    -------
    xarray.Dataset
        Coordinates ``gamma`` (mm) and ``contact`` (families present in the configuration);
        variables ``force_N(gamma, contact)``, ``radius_mm(gamma, contact)`` (mean over the
        contacts of a family, equal by symmetry), ``residual(gamma)``, ``converged(gamma)`` and
        ``impinged(gamma)`` (number of impinged contact pairs, Eq. 2.37).  Steps beyond the
        limit load of the law (the nonlocal formulation has no equilibrium there, the
        "stiffening artifact" of Ch. 2.5) are ``nan``; the attribute ``gamma_limit_mm`` is the
        last solved :math:`\gamma`.

    Notes
    -----
    For the vertical contact of the nonlocal law the force solves (Eqs 1.5, 2.17)

    .. math:: P_v = P_n\Big(\delta + \frac{P_v}{n^\mathrm{NL}(\pi)}
              + \sum_{l}\frac{P_l}{n^\mathrm{NL}(\theta_{vl})}\Big)

    where only the sphere's own other contacts enter, since the walls are rigid; this equals
    the two-sphere contact at :math:`\gamma = 2\delta`.
    """
    gamma = np.asarray(gamma, dtype=float).reshape(-1)
    if gamma.size and (gamma[0] < 0 or np.any(np.diff(gamma) < 0)):
        raise ContactError("gamma: expected non-decreasing values >= 0")
    contact_law = ContactLaw(law, int(terms), bool(radius_correction))
    sphere = Spheres(np.zeros((1, 3)), R, E, nu)
    walls0 = single_particle_walls(configuration, R, 0.0)
    families = [
        f
        for f in ("vertical", "lateral_x", "lateral_y", "oblique")
        if any(w.name == f for w in walls0)
    ]
    results = march(
        sphere,
        lambda g: single_particle_walls(configuration, R, 0.5 * g),
        contact_law,
        gamma,
        tol=tol,
    )
    force = np.full((gamma.size, len(families)), np.nan)
    radius = np.full_like(force, np.nan)
    residual = np.full(gamma.size, np.nan)
    impinged = np.zeros(gamma.size, dtype=np.int64)
    converged = np.zeros(gamma.size, dtype=bool)
    limit = 0.0
    for m, res in enumerate(results):
        if res is None:
            continue
        c = res.contacts
        sphere.position = res.position
        a = res.radius
        if radius_correction:
            a = effective_radius(a, res.force, c.gamma, c, sphere)
        names = np.array([walls0[w].name for w in c.wall])
        for f, family in enumerate(families):
            sel = names == family
            force[m, f] = res.force[sel].mean()
            radius[m, f] = a[sel].mean()
        residual[m] = res.residual
        converged[m] = res.converged
        impinged[m] = impinged_pairs(a, res.force, c, sphere)[0].size
        limit = gamma[m]
    ds = xr.Dataset(
        {
            "force_N": (("gamma", "contact"), force, {"units": "N", "long_name": "contact force"}),
            "radius_mm": (
                ("gamma", "contact"),
                radius,
                {
                    "units": "mm",
                    "long_name": "effective contact radius a'"
                    if radius_correction
                    else "contact radius a",
                },
            ),
            "residual": (
                "gamma",
                residual,
                {"units": "1", "long_name": "force residual relative to the mean contact force"},
            ),
            "converged": ("gamma", converged, {"long_name": "equilibrium found to tolerance"}),
            "impinged": (
                "gamma",
                impinged,
                {"units": "1", "long_name": "impinged contact pairs (Eq. 2.37)"},
            ),
        },
        coords={
            "gamma": (
                "gamma",
                gamma,
                {"units": "mm", "long_name": "two-particle-equivalent displacement 2 delta"},
            ),
            "contact": ("contact", families, {"long_name": "contact family"}),
        },
        attrs={
            "configuration": configuration,
            "law": law,
            "terms": int(terms),
            "radius_correction": int(bool(radius_correction)),
            "E_MPa": float(E),
            "nu": float(nu),
            "R_mm": float(R),
            "tolerance": float(tol),
            "gamma_limit_mm": float(limit),
        },
    )
    return ds
