r"""Random polydisperse packings in a cylindrical die and their die compaction (Ch. 1.2).

The initial packing is deterministic by seed: radii are drawn from a uniform distribution of
diameters, centres uniformly in the die, and the top punch is then lowered with soft-sphere
relaxation to just above the height at which it jams (:mod:`._jamming`): a dense packing
without load, whose contact network forms in the first load step.

Die compaction moves the top punch down from the packing height :math:`H_0` in load steps to
the target relative density, then back.  Relative density is the particle volume over the die
volume between the punches, :math:`\rho = V_p / (\pi R_\mathrm{die}^2 H)`.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from contact import ContactError
from contact.plastic_contact import ELASTIC, PLASTIC, UNLOADING

from ._contacts import CYLINDER, PAIR, effective_radius, impinged_pairs
from ._heckel import HECKEL_WINDOW, heckel_yield_pressure
from ._jamming import REL_TOL, jam, relax
from ._march import march
from ._model import ContactLaw, CylindricalDie, Plane, Spheres
from ._options import SolverOptions
from ._plastic import PlasticSteps

__all__ = ["Packing", "die_compaction", "die_walls", "random_packing", "spatial_order"]


class Packing:
    """Spheres in a cylindrical die between a bottom punch at z = 0 and a top punch at z = H.

    Attributes
    ----------
    spheres : Spheres
    die_radius : float
        mm.
    height : float
        Distance between the punches, mm.
    """

    def __init__(self, spheres: Spheres, die_radius: float, height: float):
        self.spheres = spheres
        self.die_radius = float(die_radius)
        self.height = float(height)

    @property
    def relative_density(self) -> float:
        """Particle volume over die volume between the punches."""
        return self.spheres.volume / (np.pi * self.die_radius**2 * self.height)


def die_walls(die_radius: float, height: float) -> list:
    """Bottom punch (z = 0), top punch (z = ``height``) and the die wall."""
    return [
        Plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), name="bottom_punch"),
        Plane(point=(0.0, 0.0, height), normal=(0.0, 0.0, -1.0), name="punch"),
        CylindricalDie(radius=die_radius, name="die"),
    ]


def spatial_order(x: NDArray) -> NDArray:
    """Permutation that puts the centres ``x`` in the leaf order of a k-d tree.

    Neighbours then lie close in memory, and the contact loops of FIRE read and scatter
    within the cache, which matters once their arrays outgrow the L2 cache of a core.  The
    order is that of ``scipy.spatial.cKDTree.indices``.
    """
    return cKDTree(x).indices


def random_packing(
    n: int,
    *,
    diameter_range_mm: tuple[float, float] = (0.106, 0.355),
    density: float = 0.5,
    jammed: bool = True,
    overlap: float = 1e-4,
    aspect_ratio: float = 1.0,
    E: float = 1.0e3,
    nu: float = 0.3,
    seed: int = 0,
) -> Packing:
    """Random polydisperse packing of ``n`` spheres in a cylindrical die.

    Parameters
    ----------
    n : int
        Number of spheres.
    diameter_range_mm : (float, float)
        Diameters are uniform in this range, mm (default the 106-355 µm sieve cut).
    density : float
        Relative density at which the centres are placed; it sets the die radius.
    jammed : bool
        Lower the top punch until the packing just jams (:func:`._jamming.jam`); the packing
        then sits just below its jamming density (the densest punch height, to 0.2 %, at
        which it carries no load).  Otherwise the overlaps are removed at ``density``.
    overlap : float
        Largest overlap of the result relative to the smallest radius.
    aspect_ratio : float
        Height over die diameter at ``density``.
    E, nu : float
        Elastic constants of all spheres (MPa, -); change ``packing.spheres.E`` for mixtures.
    seed : int
        Seed of :func:`numpy.random.default_rng`; the packing is a deterministic function of
        the arguments.  The spheres are numbered in the spatial order of
        :func:`spatial_order`, at placement and again at the end, so that neighbours are
        close in memory; give a packing of your own that order for the same speed.

    Returns
    -------
    Packing

    Raises
    ------
    ContactError
        ``jammed=False`` and ``density`` is above the jamming density, so that overlaps remain.
    """
    rng = np.random.default_rng(seed)
    lo, hi = diameter_range_mm
    R = 0.5 * rng.uniform(lo, hi, n)
    volume = np.sum(4.0 / 3.0 * np.pi * R**3)
    die_radius = (volume / (density * 2.0 * np.pi * aspect_ratio)) ** (1.0 / 3.0)
    height = 2.0 * aspect_ratio * die_radius
    r = (die_radius - R) * np.sqrt(rng.uniform(0.0, 1.0, n))
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    z = rng.uniform(R, height - R)
    x = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    # uniform centres and their radii, numbered in space: the same distribution
    order = spatial_order(x)
    x, R = x[order], R[order]
    if jammed:
        x, height = jam(x, R, die_radius, height, overlap=overlap)
    else:
        x, worst = relax(
            x,
            R,
            die_radius,
            height,
            f_tol=1e-4 * overlap**1.5 * R.min(),
            rel_tol=REL_TOL,
            zero=0.1 * overlap * R.min(),
        )
        if worst > overlap * R.min():
            raise ContactError(
                f"density: {density} is above the jamming density of this packing "
                f"(overlaps of {worst / R.min():.2g} R_min remain); use jammed=True"
            )
    order = spatial_order(x)
    return Packing(Spheres(x[order], R[order], E, nu), die_radius, height)


def _statistics(result, packing: Packing, walls, law: ContactLaw, height: float) -> dict:
    c = result.contacts
    P = result.force
    loaded = P > 0
    names = np.array(["" if w < 0 else walls[w].name for w in c.wall])
    area = np.pi * packing.die_radius**2
    spheres = Spheres(
        result.position, packing.spheres.radius, packing.spheres.E, packing.spheres.nu
    )
    a = result.radius
    if law.radius_correction:
        a = effective_radius(a, P, c.gamma, c, spheres)
    n_contacts = np.bincount(c.i[loaded], minlength=len(spheres)) + np.bincount(
        c.j[loaded & (c.j >= 0)], minlength=len(spheres)
    )
    pair = loaded & (c.kind == PAIR)
    row = {
        "height_mm": height,
        "relative_density": spheres.volume / (area * height),
        "punch_pressure_MPa": P[names == "punch"].sum() / area,
        "bottom_pressure_MPa": P[names == "bottom_punch"].sum() / area,
        "wall_pressure_MPa": P[names == "die"].sum() / (2.0 * np.pi * packing.die_radius * height),
        "coordination": float(n_contacts.mean()),
        "rattlers": int(np.sum(n_contacts == 0)),
        "mean_force_N": P[pair].mean() if pair.any() else 0.0,
        "max_force_N": P[loaded].max() if loaded.any() else 0.0,
        "force_cv": P[pair].std() / P[pair].mean() if pair.any() else 0.0,
        "residual": result.residual,
        "impingements": impinged_pairs(a, P, c, spheres)[0].size,
        "iterations": result.iterations,
        "contacts": int(loaded.sum()),
        "wall_contacts": int(np.sum(loaded & (c.kind == CYLINDER))),
    }
    if law.plastic:
        state = result.state
        row.update(
            plastic_contacts=int(np.sum(loaded & (state == PLASTIC))),
            elastic_contacts=int(np.sum(loaded & (state == ELASTIC))),
            unloading_contacts=int(np.sum(loaded & (state == UNLOADING))),
            dissipated_work_Nmm=result.plastic_work,
            elastic_energy_Nmm=result.elastic_energy,
            punch_work_Nmm=result.work,
            heckel=-np.log(1.0 - row["relative_density"]),
            active_set_passes=result.passes,
            conflicts=result.conflicts,
        )
    return row


_UNITS = {
    "height_mm": ("mm", "distance between the punches"),
    "relative_density": ("1", "particle volume over die volume between the punches"),
    "punch_pressure_MPa": ("MPa", "top punch force over die cross-section"),
    "bottom_pressure_MPa": ("MPa", "bottom punch force over die cross-section"),
    "wall_pressure_MPa": ("MPa", "die-wall normal force over wall area between the punches"),
    "coordination": ("1", "mean number of loaded contacts per particle (walls included)"),
    "rattlers": ("1", "particles without a loaded contact"),
    "mean_force_N": ("N", "mean particle-particle contact force"),
    "max_force_N": ("N", "largest contact force"),
    "force_cv": ("1", "coefficient of variation of the particle-particle contact forces"),
    "residual": ("1", "force residual relative to the mean contact force"),
    "impingements": ("1", "impinged contact pairs (Eq. 2.37)"),
    "iterations": ("1", "Newton iterations of the last sub-step"),
    "contacts": ("1", "loaded contacts"),
    "wall_contacts": ("1", "loaded particle-die contacts"),
}
_PLASTIC_UNITS = {
    "plastic_contacts": ("1", "loaded contacts on their loading law beyond first yield"),
    "elastic_contacts": ("1", "loaded contacts on their loading law before first yield"),
    "unloading_contacts": ("1", "loaded contacts on their elastic unloading branch"),
    "dissipated_work_Nmm": ("N mm", "plastic work dissipated by the contacts so far"),
    "elastic_energy_Nmm": ("N mm", "elastic energy stored in the contacts"),
    "punch_work_Nmm": ("N mm", "work of the top punch so far (trapezoidal rule)"),
    "heckel": ("1", "ln 1/(1 - relative density), the ordinate of the Heckel plot"),
    "active_set_passes": ("1", "active-set passes of the last sub-step"),
    "conflicts": ("1", "contacts left at the kink of their law by the active set"),
}


def die_compaction(
    packing: Packing,
    law: ContactLaw,
    *,
    target_density: float = 0.85,
    loading_steps: int = 20,
    unloading_steps: int = 10,
    tol: float = 1e-8,
    options: SolverOptions = SolverOptions(),  # noqa: B008 (frozen, shared safely)
    unloaded_pressure: float = 1e-3,
) -> xr.Dataset:
    r"""Compact a packing with the top punch to ``target_density``, then unload.

    Parameters
    ----------
    packing : Packing
        Initial packing; the top punch starts at ``packing.height``.
    law : ContactLaw
        An elastic law, or a plastic one (``law.plastic``: the spheres are elastic-perfectly
        plastic, their contacts keep their history, :class:`contact.packing.PlasticSteps`).
    target_density : float
        Relative density at the end of loading.
    loading_steps, unloading_steps : int
        Recorded steps (equal punch displacements); the solver sub-divides them as needed.
        An elastic law unloads back to the start of the punch.  A plastic law unloads to zero
        punch force: a probe step of a tenth of a loading step, then ``unloading_steps``
        equal steps over twice the span its slope extrapolates to zero force, and further
        chunks of as many steps, each twice as long, until the punch pressure is at most
        ``unloaded_pressure`` of its largest (after a failed step once more, an eighth as
        long).
    tol : float
        Relative force residual required at every step.
    options : SolverOptions
        Tunables of the solver of every load step (:func:`contact.packing.solve_step`).
    unloaded_pressure : float
        Plastic laws: fraction of the largest punch pressure at which the compact counts as
        unloaded (free of the punch, a compact without load is a mechanism in the die).

    Returns
    -------
    xarray.Dataset
        Dimension ``step``; coordinates ``punch_displacement_mm`` and ``phase`` ("loading",
        "unloading"); per-step variables of ``_UNITS`` (punch, bottom and wall pressure,
        relative density, coordination, force statistics, residual, impingement count,
        Eq. 2.37).  Steps the solver could not reach are ``nan``.  A plastic law adds the
        per-step numbers of plastic, elastic (loading before yield) and unloading contacts,
        the dissipated plastic work, the stored elastic energy, the punch work, the Heckel
        ordinate :math:`\ln 1/(1-\rho)` and the active-set passes and conflicts, and the
        attributes ``max_density``, ``max_punch_pressure_MPa``, ``unloaded_height_mm`` and
        ``unloaded_density`` (where the punch leaves the compact, extrapolated from the last two
        steps by the 3/2 power of the elastic branches), ``final_pressure_fraction`` (punch
        pressure of the last step over the largest: the steps near zero load may fail, the
        programme then ends at the last one solved), ``springback`` (axial
        recovery :math:`(H_0 - H_\mathrm{min})/H_\mathrm{min}`),
        ``residual_wall_pressure_MPa`` (die-wall force over the wall of the unloaded compact),
        the Heckel fit of the loading (:func:`contact.packing.heckel_yield_pressure`:
        ``heckel_yield_pressure_MPa``, ``heckel_intercept``, ``heckel_r2``,
        ``heckel_window``) and ``energy_balance_error`` (largest
        :math:`|W_\mathrm{punch} - W_e - W_p|` over the largest punch work).
    """
    H0 = packing.height
    area = np.pi * packing.die_radius**2
    H_end = packing.spheres.volume / (area * target_density)
    if H_end >= H0:
        raise ContactError(
            "target_density: must exceed the initial relative density "
            f"{packing.relative_density:.3f}"
        )
    s_end = H0 - H_end

    def walls_at(s):
        return die_walls(packing.die_radius, H0 - s)

    def predictor(x, s_old, s_new):
        y = x.copy()
        y[:, 2] *= (H0 - s_new) / (H0 - s_old)
        return y

    if law.plastic:
        return _plastic_compaction(
            packing,
            law,
            walls_at,
            predictor,
            s_end,
            loading_steps,
            unloading_steps,
            tol,
            options,
            target_density,
            unloaded_pressure,
        )
    s_load = np.linspace(0.0, s_end, loading_steps + 1)[1:]
    s_unload = np.linspace(s_end, 0.0, unloading_steps + 1)[1:]
    targets = np.r_[0.0, s_load, s_unload]
    results = march(
        packing.spheres,
        walls_at,
        law,
        targets,
        tol=tol,
        predictor=predictor,
        solver_options={"options": options},
    )
    rows = []
    for s, res in zip(targets, results, strict=True):
        if res is None:
            rows.append(None)
        else:
            rows.append(_statistics(res, packing, walls_at(s), law, H0 - s))
    data = {}
    for name, (units, long_name) in _UNITS.items():
        values = np.array([np.nan if r is None else r[name] for r in rows], dtype=float)
        data[name] = ("step", values, {"units": units, "long_name": long_name})
    phase = np.array(["initial"] + ["loading"] * loading_steps + ["unloading"] * unloading_steps)
    return _dataset(data, targets, phase, packing, law, target_density, tol)


def _dataset(data, targets, phase, packing, law, target_density, tol, attrs=None):
    displacement = {"units": "mm", "long_name": "top punch displacement"}
    return xr.Dataset(
        data,
        coords={
            "step": ("step", np.arange(targets.size), {"long_name": "load step"}),
            "punch_displacement_mm": ("step", targets, displacement),
            "phase": ("step", phase, {"long_name": "loading phase"}),
        },
        attrs={
            "law": law.kind,
            "terms": law.terms,
            "radius_correction": int(law.radius_correction),
            "particles": len(packing.spheres),
            "die_radius_mm": packing.die_radius,
            "initial_height_mm": packing.height,
            "target_density": target_density,
            "tolerance": tol,
            **(attrs or {}),
        },
    )


def _plastic_compaction(
    packing,
    law,
    walls_at,
    predictor,
    s_end,
    loading_steps,
    unloading_steps,
    tol,
    options,
    target_density,
    unloaded_pressure,
):
    """Loading to ``s_end`` and unloading to zero punch force of a plastic law (the active set
    and histories of :class:`._plastic.PlasticSteps`); see :func:`die_compaction`."""
    H0 = packing.height
    steps = PlasticSteps(
        law,
        packing.spheres,
        lambda res: _wall_force(res, 1),
        options.active_set_passes,
        walls_at=walls_at,
    )
    solver_options = {"options": options, "max_iter": options.plastic_max_iter}
    run = {"tol": tol, "predictor": predictor, "solver_options": solver_options}
    run.update(solve=steps.solve, accept=steps.accept)
    targets = np.linspace(0.0, s_end, loading_steps + 1)
    results = march(packing.spheres, walls_at, law, targets, **run)
    phases = ["initial"] + ["loading"] * loading_steps
    # unloading: a probe step of a tenth of a loading step, then ``unloading_steps`` steps over
    # twice the span its slope extrapolates to zero force (an elastic branch P ~ x^(3/2) ends
    # 1.5 times further than its initial slope), each further chunk of steps twice as long
    # (an eighth after a failed step, once), until the punch force is below
    # ``unloaded_pressure`` of its largest
    steps.elastic_start = True
    last = results[-1]
    top = _wall_force(last, 1) if last is not None else 0.0
    span = s_end / (10.0 * loading_steps)
    probe, retries = True, 0
    while last is not None and _wall_force(last, 1) > unloaded_pressure * top and targets[-1] > 0:
        start = Spheres(
            last.position, packing.spheres.radius, packing.spheres.E, packing.spheres.nu
        )
        s0 = targets[-1]
        count = 1 if probe else unloading_steps
        chunk = np.maximum(s0 - span * np.arange(1, count + 1), 0.0)
        # near zero load few cut-backs: the end is extrapolated, not solved at any cost
        part = march(start, walls_at, law, chunk, start=s0, max_cutbacks=3, **run)
        if probe and part[0] is not None:
            drop = _wall_force(last, 1) - _wall_force(part[0], 1)
            reach = _wall_force(last, 1) * span / drop if drop > 0.0 else s0
            span = 2.0 * min(reach, s0) / unloading_steps
        elif not probe:
            span *= 2.0
        probe = False
        done = [r is not None and _wall_force(r, 1) <= unloaded_pressure * top for r in part]
        keep = len(part) if not any(done) else done.index(True) + 1
        solved = [r is not None for r in part[:keep]]
        keep = keep if all(solved) else solved.index(False)
        targets = np.r_[targets, chunk[:keep]]
        results += part[:keep]
        phases += ["unloading"] * keep
        if keep < len(part) and not any(done):
            # a step near the end of the load failed: retry from the last state, finer
            retries += 1
            if retries > 1:
                break
            span *= 0.125
        last = results[-1]
    rows = [
        None if res is None else _statistics(res, packing, walls_at(s), law, H0 - s)
        for s, res in zip(targets, results, strict=True)
    ]
    units = {**_UNITS, **_PLASTIC_UNITS}
    data = {}
    for name, (unit, long_name) in units.items():
        values = np.array([np.nan if r is None else r[name] for r in rows], dtype=float)
        data[name] = ("step", values, {"units": unit, "long_name": long_name})
    attrs = _unloading_summary(data, targets, phases, packing, unloaded_pressure)
    attrs.update(sigma_y_MPa=float(law.sigma_y), loading=law.loading)
    return _dataset(data, targets, np.array(phases), packing, law, target_density, tol, attrs)


def _wall_force(result, wall: int) -> float:
    """Total normal force of the particles on wall ``wall`` (index in :func:`die_walls`), N."""
    return float(result.force[result.contacts.wall == wall].sum())


def _unloading_summary(data, targets, phases, packing, unloaded_pressure) -> dict:
    """Springback, residual die-wall pressure, Heckel fit and energy balance of a programme."""
    phase = np.array(phases)
    p = data["punch_pressure_MPa"][1]
    rho = data["relative_density"][1]
    H = data["height_mm"][1]
    loading = (phase == "loading") & np.isfinite(p)
    i_max = int(np.flatnonzero(loading)[-1]) if loading.any() else 0
    out = {"max_density": float(rho[i_max]), "max_punch_pressure_MPa": float(p[i_max])}
    last = int(np.flatnonzero(np.isfinite(p))[-1])
    out["final_pressure_fraction"] = float(p[last] / p[i_max]) if p[i_max] > 0 else 0.0
    # unloaded: below ``unloaded_pressure`` of the largest, or the last step reached when the
    # steps near zero load fail (the end is extrapolated from the last two either way)
    unloaded = (phase == "unloading") & (p <= unloaded_pressure * p[i_max])
    if not unloaded.any() and phase[last] == "unloading" and p[last] < 0.1 * p[i_max]:
        unloaded[last] = True
    if unloaded.any():
        # where the punch leaves the compact, from the last two steps: on elastic branches
        # P ~ x^(3/2), so P^(2/3) is linear in the punch displacement
        b = int(np.flatnonzero(unloaded)[0])
        s_zero = targets[b]
        if b - 1 > i_max and p[b - 1] > p[b] > 0.0:
            q1, q2 = p[b - 1] ** (2 / 3), p[b] ** (2 / 3)
            s_zero = targets[b] - q2 * (targets[b - 1] - targets[b]) / (q1 - q2)
            s_zero = float(max(s_zero, 0.0))
        H_zero = packing.height - s_zero
        area = np.pi * packing.die_radius**2
        wall_force = data["wall_pressure_MPa"][1][b] * 2.0 * np.pi * packing.die_radius * H[b]
        out.update(
            unloaded_height_mm=float(H_zero),
            unloaded_density=float(packing.spheres.volume / (area * H_zero)),
            springback=float((H_zero - H[i_max]) / H[i_max]),
            residual_wall_pressure_MPa=float(
                wall_force / (2.0 * np.pi * packing.die_radius * H_zero)
            ),
        )
    try:
        fit = heckel_yield_pressure(p[loading], rho[loading])
        out.update(
            heckel_yield_pressure_MPa=fit.yield_pressure,
            heckel_intercept=fit.intercept,
            heckel_r2=fit.r2,
            heckel_window=np.array(HECKEL_WINDOW),
        )
    except ContactError:
        pass
    work = data["punch_work_Nmm"][1]
    balance = data["elastic_energy_Nmm"][1] + data["dissipated_work_Nmm"][1]
    scale = np.nanmax(np.abs(work), initial=0.0)
    if scale > 0.0:
        out["energy_balance_error"] = float(np.nanmax(np.abs(work - balance)) / scale)
    return out
