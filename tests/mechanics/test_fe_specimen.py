"""Axisymmetric FE model of the specimen test (mechanics.fe, issue 21 item 3)."""

from __future__ import annotations

import math

import felupe as fem
import meshio
import numpy as np
import pytest
import xarray as xr
from scipy.optimize import brentq

import mechanics
from mechanics import fe
from mechanics.material import EndochronicDamage

H0, D0 = 27.0, 25.7
A0 = math.pi * D0**2 / 4


class NeoHookeStandIn:
    r"""Stand-in with the compax material protocol: isochoric neo-Hooke
    :math:`\tfrac\mu2(\bar I_1 - 3)` plus :math:`\tfrac K2 (J-1)^2`, and a trivial state.

    State: ``[z, phi, n]`` with :math:`z = \sum |\Delta\bar I_1|`, :math:`\phi = \bar I_1`
    and ``n`` the number of accepted updates (one per converged increment).
    """

    n_state = 3

    def __init__(self, mu: float = 1.0, bulk_modulus: float = 0.0):
        self.shear_modulus = mu
        self.bulk_modulus = bulk_modulus
        self._isochoric = fem.NeoHooke(mu=mu)

    def initial_state(self, n):
        state = np.zeros((n, self.n_state))
        state[:, 1] = 3.0
        return state

    def update(self, F, state):
        Ff = np.ascontiguousarray(F.transpose(1, 2, 0))[..., None]
        P = self._isochoric.gradient([Ff, None])[0][..., 0].transpose(2, 0, 1)
        A = self._isochoric.hessian([Ff, None])[0][..., 0].transpose(4, 0, 1, 2, 3)
        J = np.linalg.det(F)
        iFT = np.linalg.inv(F).transpose(0, 2, 1)
        K = self.bulk_modulus
        P = P + (K * (J - 1.0) * J)[:, None, None] * iFT
        A = (
            A
            + np.einsum("n,nij,nkl->nijkl", K * J * (2.0 * J - 1.0), iFT, iFT)
            - np.einsum("n,nil,nkj->nijkl", K * (J - 1.0) * J, iFT, iFT)
        )
        I1 = J ** (-2.0 / 3.0) * np.einsum("nki,nki->n", F, F)
        new = state.copy()
        new[:, 0] += np.abs(I1 - state[:, 1])
        new[:, 1] = I1
        new[:, 2] += 1.0
        return P, A, new

    def state_variables(self, state):
        zero = np.zeros(state.shape[0])
        return {
            "damage": zero,
            "intrinsic_time": state[:, 0],
            "z_ref": zero,
            "phi": state[:, 1],
            "phi_max": state[:, 1],
        }


def _homogeneous_neo_hooke(strain, mu, K):
    """Nominal stress and I1bar of the laterally free homogeneous compression."""
    stress, i1 = [], []
    for eps in strain:
        lam = 1.0 - eps

        def lateral(l, lam=lam):
            J = lam * l * l
            return mu * J ** (-2 / 3) * (l - (lam**2 + 2 * l * l) / (3 * l)) + K * (J - 1) * J / l

        l = brentq(lateral, 0.5, 2.0, xtol=1e-15) if eps else 1.0
        J = lam * l * l
        P33 = mu * J ** (-2 / 3) * (lam - (lam**2 + 2 * l * l) / (3 * lam)) + K * (J - 1) * J / lam
        stress.append(-P33)
        i1.append(J ** (-2 / 3) * (lam**2 + 2 * l * l))
    return np.array(stress), np.array(i1)


@pytest.fixture(scope="module")
def stand_in():
    return NeoHookeStandIn(mu=1.0)


@pytest.fixture(scope="module")
def bonded(stand_in):
    strain = mechanics.strain_path([0.2, 0.1, 0.15], step=0.025)
    mesh = fe.specimen_mesh(H0, D0, n_radial=8, n_axial=8, grading=2.0)
    return fe.simulate_specimen(
        stand_in, strain, height_mm=H0, diameter_mm=D0, mesh=mesh, progress=False
    )


def test_reaction_force_of_a_homogeneous_case_integrates_2_pi_r(stand_in):
    strain = mechanics.strain_path([0.2, 0.05, 0.15], step=0.025)
    options = fe.SpecimenOptions(bulk_modulus=500.0)
    result = fe.simulate_specimen(
        stand_in,
        strain,
        height_mm=H0,
        diameter_mm=D0,
        platens="frictionless",
        mesh=fe.specimen_mesh(H0, D0, n_radial=4, n_axial=5, grading=3.0),
        options=options,
        progress=False,
    )
    stress, i1 = _homogeneous_neo_hooke(strain, 1.0, 500.0)
    np.testing.assert_allclose(result.curve["force_N"], stress * A0, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(result.curve["stress_MPa"], stress, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.curve["displacement_mm"], strain * H0)
    # the state is accepted once per converged increment, never per Newton iterate
    z = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(np.concatenate([[3.0], i1]))))[1:]])
    quadrature = result.quadrature
    np.testing.assert_allclose(quadrature["intrinsic_time"].isel(turning_point=-1), z[-1])
    stats = result.statistics
    assert stats.material_updates <= stats.newton_iterations + stats.increments


def test_bonded_platens_barrel_and_stiffen(stand_in, bonded):
    fields = bonded.fields.isel(turning_point=0)  # the peak at 20 %
    r_ref, z_ref = fields["node_r_mm"].values, fields["node_z_mm"].values
    rim = r_ref == D0 / 2
    mid = fields["deformed_r_mm"].values[rim & (z_ref == 0.0)][0]
    top = fields["deformed_r_mm"].values[rim & (z_ref == H0 / 2)][0]
    assert top == pytest.approx(D0 / 2)
    assert mid > top + 1.0
    frictionless = fe.simulate_specimen(
        stand_in,
        bonded.curve["strain_1"].values,
        height_mm=H0,
        diameter_mm=D0,
        platens="frictionless",
        mesh=bonded.mesh,
        progress=False,
    )
    loaded = bonded.curve["strain_1"].values > 0
    ratio = bonded.curve["stress_MPa"].values[loaded] / frictionless.curve["stress_MPa"][loaded]
    assert np.all(ratio > 1.05)


def _real_material():
    return EndochronicDamage(mechanics.presets.load("85-15"), bulk_modulus=0.0)


@pytest.mark.slow
@pytest.mark.parametrize(("material", "step"), [("stand-in", 0.04), ("85-15", 0.02)])
def test_mesh_convergence_of_the_bonded_peak_force(stand_in, material, step):
    """Three meshes refined by 3, the differences of the peak force shrink by at least 2x
    per refinement (issue 21). The bonded edge meets the free surface in a stress
    singularity, so the force converges like h^0.6-0.7: halving the cells is not enough."""
    strain = mechanics.strain_path([0.16], step=step)
    peaks = []
    for n in (4, 12, 36):
        mesh = fe.specimen_mesh(H0, D0, n_radial=n, n_axial=n, grading=4.0)
        result = fe.simulate_specimen(
            stand_in if material == "stand-in" else _real_material(),
            strain, height_mm=H0, diameter_mm=D0, mesh=mesh, progress=False,
        )  # fmt: skip
        peaks.append(result.curve["force_N"].max().item())
    differences = np.abs(np.diff(peaks))
    assert differences[0] >= 2.0 * differences[1]
    assert differences[1] < 0.02 * peaks[-1]


@pytest.mark.slow
def test_bonded_85_15_runs_through_reversals_and_barrels():
    """Two cycles with bonded platens: the increments converge through the reversals of
    Eq. 5.34 (decisions frozen per increment), the specimen barrels and the nominal
    stress exceeds the homogeneous one at the peak."""
    strain = mechanics.cyclic_path(0.16, 0.08, 2, step=8e-3)
    mesh = fe.specimen_mesh(H0, D0, n_radial=6, n_axial=6, grading=2.0)
    result = fe.simulate_specimen(
        _real_material(), strain, height_mm=H0, diameter_mm=D0, mesh=mesh, progress=False
    )
    stress = result.curve["stress_MPa"].values
    peak = int(np.argmax(strain))
    homogeneous = mechanics.simulate_uniaxial(mechanics.presets.load("85-15"), strain)
    assert stress[peak] > homogeneous[peak]
    fields = result.fields.isel(turning_point=0)
    rim = fields["node_r_mm"].values == D0 / 2
    z = fields["node_z_mm"].values
    mid = fields["deformed_r_mm"].values[rim & (z == 0.0)][0]
    top = fields["deformed_r_mm"].values[rim & (z == H0 / 2)][0]
    assert mid > top
    assert np.all(result.curve["reversal_conflicts"].values >= 0)
    damage = fields["damage"].values
    assert np.all((damage >= 0.0) & (damage < 1.0))


@pytest.mark.slow
@pytest.mark.parametrize("n_cycles", [3, 20])
def test_frictionless_equals_the_homogeneous_model(n_cycles):
    """Issue 21's criterion: the 85-15 programme (20 cycles 16/8 %) within 0.5 % of the peak
    stress of simulate_uniaxial on the same path."""
    strain = mechanics.cyclic_path(0.16, 0.08, n_cycles, step=4e-3)
    result = fe.simulate_specimen(
        _real_material(),
        strain,
        height_mm=H0,
        diameter_mm=D0,
        platens="frictionless",
        mesh=fe.specimen_mesh(H0, D0, n_radial=4, n_axial=4),
        progress=False,
    )
    expected = mechanics.simulate_uniaxial(mechanics.presets.load("85-15"), strain)
    error = np.abs(result.curve["stress_MPa"].values - expected).max()
    assert error <= 5e-3 * expected.max()


def _has_units(dataset: xr.Dataset) -> bool:
    names = [*dataset.data_vars, *dataset.coords]
    return all("units" in dataset[name].attrs or name in ("sector", "ring") for name in names)


def test_fields_are_written_to_netcdf_and_vtu(bonded, tmp_path):
    written = bonded.write(tmp_path / "fields.nc", tmp_path / "vtu")
    assert len(written) == 1 + bonded.fields.sizes["turning_point"] + 1
    with xr.open_dataset(tmp_path / "fields.nc") as ds:
        assert _has_units(ds)
        assert all("long_name" in ds[name].attrs for name in ds.data_vars)
        assert ds["damage"].dims == ("turning_point", "cell")
        np.testing.assert_allclose(ds["stress_MPa"], bonded.curve["stress_MPa"])
    mesh = meshio.read(tmp_path / "vtu" / "turning_point_000.vtu")
    assert mesh.cells_dict["quad"].shape == (bonded.mesh.n_cells, 4)
    np.testing.assert_allclose(
        mesh.cell_data["von_mises_MPa"][0], bonded.fields["von_mises_MPa"].isel(turning_point=0)
    )
    assert not list(tmp_path.rglob("*.tmp"))
    assert "turning_point_002.vtu" in (tmp_path / "vtu" / "fields.pvd").read_text()


def test_a_failing_increment_says_where_and_leaves_no_output(stand_in, tmp_path):
    strain = mechanics.strain_path([0.2], step=0.1)
    with pytest.raises(fe.IncrementError, match=r"increment 1 of 3 .*strain 0 -> 0\.1") as info:
        fe.simulate_specimen(
            stand_in,
            strain,
            height_mm=H0,
            diameter_mm=D0,
            mesh=fe.specimen_mesh(H0, D0, n_radial=4, n_axial=4),
            options=fe.SpecimenOptions(max_iterations=1),
            progress=False,
            netcdf_path=tmp_path / "fields.nc",
            vtu_dir=tmp_path / "vtu",
        )
    assert info.value.increment == 1 and info.value.strain == pytest.approx(0.1)
    assert info.value.residual > 1e-8 and "smaller strain step" in str(info.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("n_radial", "n_axial"), [(3, 8), (8, 2)])
def test_a_too_coarse_mesh_is_refused(n_radial, n_axial):
    with pytest.raises(fe.SpecimenError, match="too coarse"):
        fe.specimen_mesh(H0, D0, n_radial=n_radial, n_axial=n_axial)


def test_bad_input_names_the_field(stand_in):
    with pytest.raises(fe.SpecimenError, match="material.bulk_modulus"):
        fe.simulate_specimen(
            NeoHookeStandIn(bulk_modulus=10.0), [0.0, 0.01], height_mm=H0, diameter_mm=D0
        )
    with pytest.raises(fe.SpecimenError, match="platens"):
        fe.simulate_specimen(stand_in, [0.0], height_mm=H0, diameter_mm=D0, platens="glued")
    with pytest.raises(fe.SpecimenError, match="mesh: expected a mesh of the 27.0 x 25.7"):
        fe.simulate_specimen(
            stand_in, [0.0], height_mm=H0, diameter_mm=D0, mesh=fe.specimen_mesh(20.0, D0)
        )


def test_turning_points_are_the_reversals_and_the_end():
    strain = mechanics.strain_path([0.3, 0.1, 0.1, 0.2], step=0.1)
    np.testing.assert_array_equal(fe.turning_points(strain), [3, 5, 6])
    np.testing.assert_array_equal(fe.turning_points([0.0]), [0])


def test_mesh_cells_are_counter_clockwise_in_felupe_coordinates():
    mesh = fe.specimen_mesh(H0, D0, n_radial=5, n_axial=7, grading=3.0)
    region = fem.RegionQuad(fem.Mesh(mesh.points_rz[:, ::-1].copy(), mesh.cells, "quad"))
    assert np.all(region.dV > 0)
    assert region.dV.sum() == pytest.approx(D0 / 2 * H0 / 2)
    sizes = np.diff(mesh.r_edges_mm)
    assert sizes[0] / sizes[-1] == pytest.approx(3.0)


def test_tessellation_averages_a_linear_field_to_the_ring_means(bonded):
    quadrature = bonded.quadrature.copy()
    r = quadrature["r_mm"].broadcast_like(quadrature["damage"])
    quadrature["damage"] = r.transpose(*quadrature["damage"].dims)
    quadrature["intrinsic_time"] = abs(quadrature["z_mm"]).broadcast_like(quadrature["damage"])
    result = fe.SpecimenResult(
        bonded.curve, bonded.fields, quadrature, bonded.mesh, bonded.statistics
    )
    grid = fe.tessellation_average(result)
    assert grid["damage"].dims == ("turning_point", "disc", "sector", "ring")
    edges = grid["ring_edge_mm"].values
    a, b = edges[:-1], edges[1:]
    ring_mean = 2.0 / 3.0 * (b**3 - a**3) / (b**2 - a**2)
    np.testing.assert_allclose(grid["damage"].values, np.broadcast_to(ring_mean, (3, 3, 20, 20)))
    disc_mean = np.array([H0 / 3, H0 / 12, H0 / 3])
    np.testing.assert_allclose(
        grid["intrinsic_time"].isel(turning_point=0, sector=0).values,
        np.broadcast_to(disc_mean[:, None], (3, 20)),
    )
    np.testing.assert_allclose(grid["coverage"], 1.0)
    assert _has_units(grid)
