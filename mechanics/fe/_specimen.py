"""Axisymmetric finite-element model of the specimen test between rigid platens (FElupe)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from importlib import metadata
from os import PathLike
from typing import Literal

import felupe as fem
import numpy as np
import xarray as xr
from numpy.typing import ArrayLike
from tqdm.auto import tqdm

from mechanics._parameters import EndochronicParameters
from mechanics.fe._adapter import MaterialAdapter
from mechanics.fe._errors import IncrementError, SpecimenError
from mechanics.fe._fields import point_fields
from mechanics.fe._mesh import SpecimenMesh, specimen_mesh
from mechanics.fe._results import cell_fields, curve_dataset, quadrature_fields
from mechanics.material import MaterialError

__all__ = [
    "Platens",
    "SolverStatistics",
    "SpecimenOptions",
    "SpecimenResult",
    "simulate_specimen",
    "turning_points",
]

Platens = Literal["frictionless", "bonded"]

_BULK_FACTOR = 1000.0
#: Solves of one increment with updated reversal decisions before conflicts are accepted.
REVERSAL_PASSES = 4
#: Halvings of an increment that does not converge before it is declared failed.
MAX_CUTBACKS = 4


@dataclass(frozen=True)
class SpecimenOptions:
    r"""Numerical options of :func:`simulate_specimen`.

    Attributes
    ----------
    bulk_modulus : float or None, default None
        Bulk modulus :math:`K` (MPa) of the volumetric energy
        :math:`U(\bar J) = \tfrac K2 (\bar J - 1)^2` of the mixed formulation; None takes
        1000 times the material's shear modulus (the material's own nearly incompressible
        default).
    tolerance : float, default 1e-8
        Newton convergence: the residual norm on the free degrees of freedom relative to
        the norm of the reactions (FElupe's criterion).
    max_iterations : int, default 40
        Newton iterations per pass of an increment before it is halved (near the cusp of
        the damage law at its historical maximum, Eq. 5.13 with p < 1, Newton converges
        slowly).
    """

    bulk_modulus: float | None = None
    tolerance: float = 1e-8
    max_iterations: int = 40

    def __post_init__(self) -> None:
        if self.bulk_modulus is not None and not (
            math.isfinite(self.bulk_modulus) and self.bulk_modulus > 0.0
        ):
            raise SpecimenError(
                f"options.bulk_modulus: expected a positive modulus in MPa or None, "
                f"got {self.bulk_modulus!r}"
            )
        if not (math.isfinite(self.tolerance) and 0.0 < self.tolerance < 1.0):
            raise SpecimenError(
                "options.tolerance: expected a relative residual in (0, 1), "
                f"got {self.tolerance!r}"
            )
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 1:
            raise SpecimenError(
                f"options.max_iterations: expected a positive integer, got {self.max_iterations!r}"
            )


@dataclass(frozen=True)
class SolverStatistics:
    """Counts and times of a specimen simulation.

    Attributes
    ----------
    increments : int
        Load increments (path points).
    newton_iterations : int
        Newton iterations over all increments.
    material_updates : int
        Calls of ``material.update`` (one per residual evaluation).
    material_seconds : float
        Wall time in ``material.update`` (with the array layout changes).
    wall_seconds : float
        Wall time of the increments (material, assembly and linear solves).
    """

    increments: int
    newton_iterations: int
    material_updates: int
    material_seconds: float
    wall_seconds: float


@dataclass(frozen=True, eq=False)
class SpecimenResult:
    """Result of :func:`simulate_specimen`.

    Attributes
    ----------
    curve : xarray.Dataset
        Nominal curve on dimension ``step``: ``strain_1``, ``stress_MPa``, ``force_N``,
        ``displacement_mm`` (compression positive), ``newton_iterations`` (all passes)
        and ``reversal_conflicts``.
    fields : xarray.Dataset
        Fields at the turning points of the path (dimension ``turning_point``) per cell
        (volume-weighted average of the quadrature points): see
        :data:`mechanics.fe.FIELD_ATTRS`; cell centres ``r_mm``, ``z_mm`` in the
        reference configuration; ``deformed_r_mm``, ``deformed_z_mm`` per ``node``; the
        connectivity ``cell_nodes(cell, corner)``.
    quadrature : xarray.Dataset
        The same fields per quadrature point (dimensions ``turning_point``, ``cell``,
        ``point``) with reference coordinates and volumes ``volume_mm3`` (full ring,
        :math:`2\\pi r\\,dA`); used by :func:`mechanics.fe.tessellation_average`.
    mesh : SpecimenMesh
    statistics : SolverStatistics
    """

    curve: xr.Dataset
    fields: xr.Dataset
    quadrature: xr.Dataset
    mesh: SpecimenMesh
    statistics: SolverStatistics

    def write(
        self, netcdf_path: str | PathLike | None = None, vtu_dir: str | PathLike | None = None
    ) -> list:
        """Write the curve and fields to netCDF and/or VTU (see :func:`write_fields`)."""
        from mechanics.fe._output import write_fields

        return write_fields(self, netcdf_path=netcdf_path, vtu_dir=vtu_dir)


def turning_points(strain: ArrayLike) -> np.ndarray:
    """Indices of the reversals of a strain path and of its last point.

    A reversal is the last point before the direction of the path changes, compared
    with the last nonzero increment (holds are skipped).

    Parameters
    ----------
    strain : (n,) array_like of float

    Returns
    -------
    (k,) int64 ndarray
        Sorted indices, ending with ``n - 1``.
    """
    strain = np.asarray(strain, dtype=float)
    moving = np.flatnonzero(np.diff(strain) != 0.0)
    direction = np.sign(np.diff(strain)[moving])
    reversal = moving[:-1][direction[1:] != direction[:-1]] + 1
    return np.unique(np.append(reversal, strain.size - 1)).astype(np.int64)


def _material(material):
    if isinstance(material, EndochronicParameters):
        from mechanics.material import EndochronicDamage

        return EndochronicDamage(material, bulk_modulus=0.0)
    for name in ("n_state", "initial_state", "update", "state_variables", "shear_modulus"):
        if not hasattr(material, name):
            raise SpecimenError(
                f"material: expected mechanics.EndochronicParameters or a material with "
                f"n_state, initial_state, update, state_variables, shear_modulus and "
                f"bulk_modulus (mechanics.material.EndochronicDamage); {name!r} is missing"
            )
    if material.bulk_modulus != 0.0:
        raise SpecimenError(
            f"material.bulk_modulus: expected 0.0, the isochoric part only (the mixed "
            f"u-p-J formulation adds U(J) itself, with options.bulk_modulus); got "
            f"{material.bulk_modulus!r}: build it as EndochronicDamage(params, bulk_modulus=0.0)"
        )
    return material


def _strain(strain: ArrayLike) -> np.ndarray:
    strain = np.asarray(strain, dtype=float)
    if strain.ndim != 1 or strain.size == 0:
        raise SpecimenError(
            f"strain: expected a non-empty 1-D nominal strain path, got shape {strain.shape}"
        )
    if not np.all(np.isfinite(strain)) or strain.max() >= 1.0:
        raise SpecimenError("strain: expected finite nominal strains below 1")
    return strain


class _Monitor(fem.Plugin):
    """Counts the Newton iterations and keeps the last residual norm."""

    def __init__(self):
        self.iterations = 0
        self.fnorm = math.nan

    def after_iteration(self, context, state):
        self.iterations += 1
        self.fnorm = state.fnorm


class _Model:
    """FElupe model of the quarter section: field, solid body, boundaries."""

    def __init__(self, material, mesh: SpecimenMesh, platens: str, bulk_modulus: float):
        points_rz = mesh.points_rz
        # FElupe's axisymmetric fields: coordinate 0 axial (z), coordinate 1 radial (r)
        self.mesh = fem.Mesh(points_rz[:, ::-1].copy(), mesh.cells, "quad")
        self.region = fem.RegionQuad(self.mesh)
        self.field = fem.FieldContainer([fem.FieldAxisymmetric(self.region, dim=2)])
        self.adapter = MaterialAdapter(material)
        n_q, n_c = self.region.quadrature.npoints, self.mesh.ncells
        statevars = np.ascontiguousarray(material.initial_state(n_q * n_c).T)
        self.solid = fem.SolidBodyNearlyIncompressible(
            self.adapter.umat,
            self.field,
            bulk=bulk_modulus,
            statevars=statevars.reshape(material.n_state, n_q, n_c),
        )
        r, z = points_rz[:, 0], points_rz[:, 1]
        self.top = z == mesh.z_edges_mm[-1]
        self.boundaries = {
            "axis": fem.Boundary(self.field[0], mask=r == 0.0, skip=(1, 0)),
            "midplane": fem.Boundary(self.field[0], mask=z == 0.0, skip=(0, 1)),
            "platen": fem.Boundary(self.field[0], mask=self.top, skip=(0, 1)),
        }
        if platens == "bonded":
            self.boundaries["bonded"] = fem.Boundary(self.field[0], mask=self.top, skip=(1, 0))
        radius = self.field[0].radius
        h = self.region.h
        self.points_zr = np.einsum("cai,aqc->iqc", self.mesh.points[self.mesh.cells], h)
        self.volume = 2.0 * np.pi * radius * self.region.dV
        # the last converged increment, for the predictor of the next one
        self._previous = self.field[0].values.copy()
        self._displacement = 0.0
        self._step = 0.0

    def solve(self, displacement: float, tolerance: float, max_iterations: int, monitor):
        r"""Drive the platen to ``displacement`` (mm, downward) and return the force (N).

        Newton starts from the secant predictor: the last converged increment of the
        displacements, scaled to this increment of the platen displacement. The reversal
        decisions of Eq. 5.34 (a switch per point, which makes the residual discontinuous
        where :math:`\phi` is nearly stationary) are frozen during the iterations: taken
        at the predictor, then, after convergence, compared with the decisions at the
        solution; where they differ the increment is solved again from the same start with
        the new decisions (at most ``REVERSAL_PASSES`` times). Points still in conflict then
        keep the decision of the last converged pass, also when a pass with the new
        decisions does not converge; their number is returned.
        """
        u = self.field[0].values.copy()
        predictor = u
        if self._step != 0.0:
            predictor = u + (displacement - self._displacement) / self._step * (u - self._previous)
        self.boundaries["platen"].update(-displacement)
        dof0, dof1 = fem.dof.partition(self.field, self.boundaries)
        start = self.solid.checkpoint()
        statevars = start["results.statevars"]
        self.field[0].values = predictor.copy()
        self.adapter.reversal = None
        decisions = None
        if self.adapter.switching:
            decisions = self.adapter.reversals(self.field.extract()[0], statevars)
        best = None  # the last converged pass: (checkpoint, force, decisions, conflicts)
        for attempt in range(REVERSAL_PASSES):
            if attempt:
                self.solid.restore(start)
            self.adapter.reversal = decisions
            self.field[0].values = predictor.copy()
            ext0 = fem.dof.apply(self.field, self.boundaries, dof0)
            try:
                result = fem.newtonraphson(
                    items=[self.solid],
                    x0=self.field,
                    dof0=dof0,
                    dof1=dof1,
                    ext0=ext0,
                    tol=tolerance,
                    maxiter=max_iterations,
                    verbose=0,
                    plugins=[monitor],
                )
            except (fem.NewtonConvergenceError, MaterialError):
                if best is None:
                    self.solid.restore(start)  # back to the converged start
                    raise
                # Where imposing the free decisions has no solution (a point that reverses
                # only while it is not told to), keep the last converged pass.
                self.solid.restore(best[0])
                self.adapter.reversal = best[2]
                break
            self.field.link(result.x)
            force = -float(result.fun.reshape(-1, 2)[self.top, 0].sum())
            conflicts = 0
            if decisions is not None:
                free = self.adapter.free_reversals(self.field.extract()[0], statevars)
                conflicts = int(np.count_nonzero(free != decisions))
            best = (self.solid.checkpoint(), force, decisions, conflicts)
            if conflicts == 0:
                break
            decisions = free
        self._previous = u
        self._step = displacement - self._displacement
        self._displacement = displacement
        # the internal force at the platen dofs is the reaction, downward in compression
        return best[1], best[3]

    def snapshot(self, material) -> dict:
        """Fields at the quadrature points of the converged state."""
        results = self.solid.results
        variables = material.state_variables(
            np.ascontiguousarray(results.statevars.reshape(material.n_state, -1).T)
        )
        shape = self.volume.shape
        values = point_fields(
            results.kinematics[0],
            results.stress[0],
            variables["damage"].reshape(shape),
            variables["intrinsic_time"].reshape(shape),
        )
        values["displacement"] = self.field[0].values.copy()
        return values


def _advance(model: _Model, displacement: float, options, monitor, depth: int):
    """Solve the increment to ``displacement``; on failure, in two halves (recursively, at
    most ``MAX_CUTBACKS`` levels). Returns the force, the reversal conflicts and the
    number of extra sub-increments."""
    try:
        force, conflicts = model.solve(
            displacement, options.tolerance, options.max_iterations, monitor
        )
        return force, conflicts, 0
    except (fem.NewtonConvergenceError, MaterialError):
        if depth == MAX_CUTBACKS:
            raise
    middle = 0.5 * (model._displacement + displacement)
    _, first, extra_first = _advance(model, middle, options, monitor, depth + 1)
    force, second, extra_second = _advance(model, displacement, options, monitor, depth + 1)
    return force, first + second, 1 + extra_first + extra_second


def simulate_specimen(
    material,
    strain: ArrayLike,
    *,
    height_mm: float,
    diameter_mm: float,
    platens: Platens = "bonded",
    mesh: SpecimenMesh | None = None,
    options: SpecimenOptions | None = None,
    progress: bool = True,
    netcdf_path: str | PathLike | None = None,
    vtu_dir: str | PathLike | None = None,
) -> SpecimenResult:
    r"""Finite-element simulation of a cylindrical specimen compressed between rigid platens.

    An axisymmetric model of the quarter section :math:`0 \le r \le R`,
    :math:`0 \le z \le H_0/2` (symmetry on the axis, :math:`u_r = 0`, and at the
    mid-plane, :math:`u_z = 0`) with FElupe. The platen moves the face
    :math:`z = H_0/2` by :math:`u_z = -\varepsilon H_0/2`, one increment per point of the
    nominal strain path, so that the platen displacement over :math:`H_0` is
    :math:`\varepsilon`.

    Parameters
    ----------
    material : EndochronicParameters or material
        The parameters (the model is then
        ``mechanics.material.EndochronicDamage(material, bulk_modulus=0.0)``) or a
        material with the compax protocol (``n_state``, ``initial_state``, ``update``,
        ``state_variables``, ``shear_modulus``) built with ``bulk_modulus=0.0``.
    strain : (n,) array_like of float
        Nominal strain path, compression positive, e.g. from
        :func:`mechanics.cyclic_path`. The specimen starts undeformed and virgin at 0;
        each point is one load increment (a path that does not start at 0 begins with
        one increment to ``strain[0]``).
    height_mm, diameter_mm : float
        Specimen height :math:`H_0` and diameter :math:`D_0` from the specimen sheet.
    platens : {"bonded", "frictionless"}, default "bonded"
        ``"frictionless"``: the platen face slides freely in :math:`r` (the homogeneous
        test); ``"bonded"``: no radial slip at the platen face (the friction limit).
    mesh : SpecimenMesh, optional
        From :func:`specimen_mesh` for the same height and diameter; by default
        ``specimen_mesh(height_mm, diameter_mm)``.
    options : SpecimenOptions, optional
        Bulk modulus of the mixed formulation and Newton settings.
    progress : bool, default True
        Show a progress bar over the increments.
    netcdf_path, vtu_dir : path, optional
        If given, the result is written there after the whole path has converged
        (:func:`mechanics.fe.write_fields`); a failed run writes nothing.

    Returns
    -------
    SpecimenResult

    Raises
    ------
    IncrementError
        An increment did not converge; the message gives the increment, its nominal
        strain and the residual norm reached.
    SpecimenError
        Bad input.

    Notes
    -----
    Near-incompressibility is handled by the Q1/P0 three-field (Hu–Washizu) formulation
    of FElupe's ``SolidBodyNearlyIncompressible``,

    .. math::
        \Pi_\mathrm{int} = \int_V \hat\psi(\mathbf F)\, dV + \int_V U(\bar J)\, dV
        + \int_V p\,(J - \bar J)\, dV, \qquad U(\bar J) = \tfrac K2 (\bar J - 1)^2,

    with :math:`p` and :math:`\bar J` constant per cell and condensed statically (the
    mean-dilatation element). The material supplies only the isochoric part
    :math:`\partial\hat\psi/\partial\mathbf F` (``bulk_modulus=0.0``); the pressure
    :math:`p` is therefore not multiplied by the damage factor :math:`1 - D`. In the
    incompressible limit :math:`p` is a Lagrange multiplier, set by equilibrium, so the
    damaged response is that of the incompressible model. All volumes and forces are
    those of the full specimen: FElupe's axisymmetric forms integrate
    :math:`2\pi r\, dA`, so the reaction :math:`F` summed over the platen nodes is the
    force on the whole platen, and the nominal stress is :math:`\sigma = F/A_0`,
    :math:`A_0 = \pi D_0^2/4`.

    The material is path dependent. Each Newton iterate calls ``material.update`` once
    from the converged state of the previous increment (the stress and tangent share
    the call); FElupe keeps the trial state and accepts it only when the increment has
    converged.
    """
    material = _material(material)
    strain = _strain(strain)
    if platens not in ("frictionless", "bonded"):
        raise SpecimenError(f"platens: expected 'frictionless' or 'bonded', got {platens!r}")
    options = SpecimenOptions() if options is None else options
    if mesh is None:
        mesh = specimen_mesh(height_mm, diameter_mm)
    elif not (mesh.height_mm == height_mm and mesh.diameter_mm == diameter_mm):
        raise SpecimenError(
            f"mesh: expected a mesh of the {height_mm} x {diameter_mm} mm specimen, got one "
            f"of {mesh.height_mm} x {mesh.diameter_mm} mm"
        )
    bulk = (
        _BULK_FACTOR * material.shear_modulus
        if options.bulk_modulus is None
        else options.bulk_modulus
    )
    model = _Model(material, mesh, platens, bulk)
    area = 0.25 * math.pi * diameter_mm**2
    turning = turning_points(strain)
    force = np.empty(strain.size)
    iterations = np.empty(strain.size, dtype=np.int64)
    conflicts = np.empty(strain.size, dtype=np.int64)
    cutbacks = np.empty(strain.size, dtype=np.int64)
    snapshots = []
    turning_set = set(turning.tolist())
    start = time.perf_counter()
    bar = tqdm(total=strain.size, unit="increment", disable=not progress, desc="FE specimen")
    try:
        for n, eps in enumerate(strain):
            monitor = _Monitor()
            try:
                force[n], conflicts[n], cutbacks[n] = _advance(
                    model, 0.5 * eps * height_mm, options, monitor, 0
                )
            except (fem.NewtonConvergenceError, MaterialError) as error:
                previous = strain[n - 1] if n else 0.0
                raise IncrementError(
                    f"increment {n} of {strain.size} (nominal strain {previous:.6g} -> "
                    f"{eps:.6g}, {platens} platens) did not converge in "
                    f"{options.max_iterations} Newton iterations after {MAX_CUTBACKS} halvings: "
                    f"relative residual norm "
                    f"{monitor.fnorm:.3g} (tolerance {options.tolerance:.3g}); use a smaller "
                    f"strain step (e.g. half of {abs(eps - previous):.3g})",
                    increment=n,
                    strain=float(eps),
                    residual=float(monitor.fnorm),
                ) from error
            iterations[n] = monitor.iterations
            if n in turning_set:
                snapshots.append(model.snapshot(material))
            bar.update()
            bar.set_postfix(strain=f"{eps:.4f}", newton=monitor.iterations, refresh=False)
    finally:
        bar.close()
    statistics = SolverStatistics(
        increments=int(strain.size),
        newton_iterations=int(iterations.sum()),
        material_updates=model.adapter.n_updates,
        material_seconds=model.adapter.update_seconds,
        wall_seconds=time.perf_counter() - start,
    )
    attrs = {
        "title": "axisymmetric finite-element model of the specimen test (FElupe)",
        "platens": platens,
        "height_mm": float(height_mm),
        "diameter_mm": float(diameter_mm),
        "bulk_modulus_MPa": float(bulk),
        "shear_modulus_MPa": float(material.shear_modulus),
        "material": type(material).__name__,
        "n_radial": mesh.n_radial,
        "n_axial": mesh.n_axial,
        "compax_version": metadata.version("compax"),
        "felupe_version": fem.__version__,
        "Conventions": "CF-1.8",
    }
    curve = curve_dataset(strain, force, iterations, conflicts, height_mm, area, attrs)
    curve["cutbacks"] = (
        "step",
        cutbacks,
        {"units": "1", "long_name": "extra sub-increments of the increment (halvings)"},
    )
    quadrature = quadrature_fields(model, strain, turning, snapshots, attrs)
    fields = cell_fields(model, mesh, quadrature, snapshots, attrs)
    result = SpecimenResult(curve, fields, quadrature, mesh, statistics)
    if netcdf_path is not None or vtu_dir is not None:
        result.write(netcdf_path=netcdf_path, vtu_dir=vtu_dir)
    return result
