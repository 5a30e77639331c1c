r"""Single-particle loading programmes of Fig. 2.6 (thesis Ch. 2.5, Figs 2.9-2.12).

One sphere at the origin between rigid frictionless walls that touch it in the undeformed state:

* ``"simple"``: plates :math:`z = \pm(R - \delta)` (Fig. 2.6a);
* ``"die"``: the plates and fixed lateral walls :math:`x = \pm R`, :math:`y = \pm R` (Fig. 2.6b);
* ``"hydrostatic"``: six plates at :math:`\pm(R - \delta)` in x, y and z (Fig. 2.6c);
* ``"die_oblique"``: the die and four fixed walls perpendicular to the y-z plane, their normals
  at 37.5° from the lateral y walls, :math:`\pm(0, \cos 37.5°, \pm\sin 37.5°)`, tangent to the
  undeformed sphere (Fig. 2.6d).

The loaded (vertical) contacts are reported as the equivalent contact of two equal spheres,
:math:`\gamma = 2\delta` (DESIGN.md).  With a plastic law these are the thesis's FE
configurations of Ch. 3.3 (Fig. 3.2): simple compression between plates (SC), a sphere in a
die (DC) and under hydrostatic pressure (HC).
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike

from contact import ContactError
from contact.plastic_contact import ELASTIC, OPEN, STATES

from ._contacts import effective_radius, impinged_pairs
from ._march import march
from ._model import ContactLaw, Plane, Spheres
from ._plastic import PlasticSteps

__all__ = ["CONFIGURATIONS", "single_particle", "single_particle_walls"]

CONFIGURATIONS = ("simple", "die", "hydrostatic", "die_oblique")
OBLIQUE_ANGLE_DEG = 37.5
#: Loading configuration of the semi-mechanistic law for each configuration (Ch. 3.3)
LOADING_OF = {"simple": "SC", "die": "DC", "hydrostatic": "HC", "die_oblique": "DC"}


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
    sigma_y: float | None = None,
    loading: str | None = None,
    terms: int = 1,
    radius_correction: bool = False,
    tol: float = 1e-8,
) -> xr.Dataset:
    r"""Quasi-static compression of one sphere in a Fig. 2.6 configuration.

    Parameters
    ----------
    configuration : {"simple", "die", "hydrostatic", "die_oblique"}
        Loading configuration of Fig. 2.6a-d.
    law : {"hertz", "nonlocal", "similarity", "semimechanistic"}
        Hertz (Eqs 1.1-1.2), nonlocal (Eqs 1.3-1.5, with ``terms`` curvature terms,
        Eqs 2.19-2.35), or an elasto-plastic law with history (the similarity solution,
        Eqs 3.4-3.8, 3.14, or the semi-mechanistic law, Eqs 3.16-3.53, with elastic
        unloading, :class:`contact.PlasticContactLaw`).
    E, nu, R : float
        Young's modulus (MPa), Poisson's ratio and radius (mm) of the sphere.
    gamma : (M,) array_like
        Path of the two-particle-equivalent displacement :math:`\gamma = 2\delta` of the
        moving plates, mm, from >= 0; it may rise and fall (loading, unloading, reloading).
    sigma_y : float, optional
        Yield stress, MPa (the plastic laws only, which need it).
    loading : {"SC", "DC", "HC"}, optional
        Loading configuration of the semi-mechanistic law; by default that of the
        configuration (Ch. 3.3): ``"simple"`` -> SC, ``"die"`` and ``"die_oblique"`` -> DC,
        ``"hydrostatic"`` -> HC.
    terms : int
        Curvature-correction terms *n* (1 = uncorrected).
    radius_correction : bool
        Report :math:`a'` of Eq. 2.6 in place of *a*.
    tol : float
        Relative force residual required at every step.

    Returns
    -------
    xarray.Dataset
        For a non-decreasing path, coordinate ``gamma`` (mm); for a path that reverses,
        dimension ``step`` with coordinate ``gamma(step)``.  Coordinate ``contact`` (families
        present in the configuration); variables ``force_N``, ``radius_mm`` (mean over the
        contacts of a family, equal by symmetry) and ``state`` (index into
        :data:`contact.plastic_contact.STATES`; elastic laws: elastic or open) per step and
        contact; ``residual``, ``converged`` and ``impinged`` (number of impinged contact
        pairs, Eq. 2.37) per step; for the plastic laws also ``work_Nmm`` (work of the
        plates), ``elastic_energy_Nmm`` and ``plastic_work_Nmm``.  Steps beyond the limit
        load of the law (the nonlocal formulation has no equilibrium there, the "stiffening
        artifact" of Ch. 2.5) are ``nan``; the attribute ``gamma_limit_mm`` is the
        :math:`\gamma` of the last solved step.

    Notes
    -----
    For the vertical contact of the nonlocal law the force solves (Eqs 1.5, 2.17)

    .. math:: P_v = P_n\Big(\delta + \frac{P_v}{n^\mathrm{NL}(\pi)}
              + \sum_{l}\frac{P_l}{n^\mathrm{NL}(\theta_{vl})}\Big)

    where only the sphere's own other contacts enter, since the walls are rigid; this equals
    the two-sphere contact at :math:`\gamma = 2\delta`.  A plastic law is local: each plate
    contact is the two-sphere contact of the chosen loading law at :math:`\gamma = 2\delta`,
    and the fixed lateral walls stay unloaded.  The work of the plates is integrated by the
    trapezoidal rule over the solved sub-steps (:mod:`._plastic`).
    """
    gamma = np.asarray(gamma, dtype=float).reshape(-1)
    if gamma.size and (gamma[0] < 0 or not np.all(np.isfinite(gamma))):
        raise ContactError("gamma: expected finite values from >= 0")
    monotonic = not np.any(np.diff(gamma) < 0)
    if loading is None:
        loading = LOADING_OF[configuration] if configuration in LOADING_OF else "DC"
    contact_law = ContactLaw(
        law,
        int(terms),
        bool(radius_correction),
        None if sigma_y is None else float(sigma_y),
        loading,
    )
    sphere = Spheres(np.zeros((1, 3)), R, E, nu)
    walls0 = single_particle_walls(configuration, R, 0.0)
    families = [
        f
        for f in ("vertical", "lateral_x", "lateral_y", "oblique")
        if any(w.name == f for w in walls0)
    ]
    names0 = np.array([w.name for w in walls0])
    moving = np.isin(
        names0, ["vertical"] + (["lateral_x", "lateral_y"] * (configuration == "hydrostatic"))
    )

    def walls_at(g):
        return single_particle_walls(configuration, R, 0.5 * g)

    kwargs = {}
    if contact_law.plastic:
        # each moving plate does P d(delta) = P d(gamma) / 2
        steps = PlasticSteps(
            contact_law,
            sphere,
            lambda res: (
                0.5 * res.force[(res.contacts.wall >= 0) & moving[res.contacts.wall]].sum()
            ),
            walls_at=walls_at,
        )
        kwargs = {"solve": steps.solve, "accept": steps.accept}
    results = march(sphere, walls_at, contact_law, gamma, tol=tol, **kwargs)
    M = gamma.size
    force = np.full((M, len(families)), np.nan)
    radius = np.full_like(force, np.nan)
    state = np.full(force.shape, -1, dtype=np.int64)
    residual = np.full(M, np.nan)
    energies = np.full((3, M), np.nan)
    impinged = np.zeros(M, dtype=np.int64)
    converged = np.zeros(M, dtype=bool)
    limit = 0.0
    for m, res in enumerate(results):
        if res is None:
            continue
        c = res.contacts
        sphere.position = res.position
        a = res.radius
        if radius_correction:
            a = effective_radius(a, res.force, c.gamma, c, sphere)
        names = names0[c.wall]
        states = res.state if res.state is not None else np.where(res.force > 0, ELASTIC, OPEN)
        for f, family in enumerate(families):
            sel = names == family
            force[m, f] = res.force[sel].mean()
            radius[m, f] = a[sel].mean()
            state[m, f] = states[sel][0]
        energies[:, m] = res.work, res.elastic_energy, res.plastic_work
        residual[m] = res.residual
        converged[m] = res.converged
        impinged[m] = impinged_pairs(a, res.force, c, sphere)[0].size
        limit = gamma[m]
    dim = "gamma" if monotonic else "step"
    flags = {
        "long_name": "contact state",
        "flag_values": list(range(len(STATES))),
        "flag_meanings": " ".join(STATES),
    }
    data = {
        "force_N": ((dim, "contact"), force, {"units": "N", "long_name": "contact force"}),
        "radius_mm": (
            (dim, "contact"),
            radius,
            {
                "units": "mm",
                "long_name": "effective contact radius a'"
                if radius_correction
                else "contact radius a",
            },
        ),
        "state": ((dim, "contact"), state, flags),
        "residual": (
            dim,
            residual,
            {"units": "1", "long_name": "force residual relative to the mean contact force"},
        ),
        "converged": (dim, converged, {"long_name": "equilibrium found to tolerance"}),
        "impinged": (
            dim,
            impinged,
            {"units": "1", "long_name": "impinged contact pairs (Eq. 2.37)"},
        ),
    }
    if contact_law.plastic:
        for name, values, long_name in zip(
            ("work_Nmm", "elastic_energy_Nmm", "plastic_work_Nmm"),
            energies,
            ("work of the plates", "elastic energy stored in the contacts", "plastic work"),
            strict=True,
        ):
            data[name] = (dim, values, {"units": "N mm", "long_name": long_name})
    gamma_attrs = {"units": "mm", "long_name": "two-particle-equivalent displacement 2 delta"}
    coords = {"contact": ("contact", families, {"long_name": "contact family"})}
    if monotonic:
        coords["gamma"] = ("gamma", gamma, gamma_attrs)
    else:
        coords["step"] = ("step", np.arange(M), {"long_name": "load step"})
        coords["gamma"] = ("step", gamma, gamma_attrs)
    attrs = {
        "configuration": configuration,
        "law": law,
        "terms": int(terms),
        "radius_correction": int(bool(radius_correction)),
        "E_MPa": float(E),
        "nu": float(nu),
        "R_mm": float(R),
        "tolerance": float(tol),
        "gamma_limit_mm": float(limit),
    }
    if contact_law.plastic:
        attrs.update(sigma_y_MPa=float(sigma_y), loading=loading)
    return xr.Dataset(data, coords=coords, attrs=attrs)
