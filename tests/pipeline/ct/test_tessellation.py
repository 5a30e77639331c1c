"""Radial tessellation: thesis element volumes, known fractions, axis fitting, lazy input."""

from __future__ import annotations

import numpy as np
import pytest
import tifffile
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline import InputError
from pipeline.ct import SpecimenAxis, fit_axis, radial_tessellation, slice_centroids
from pipeline.io.ct_stack import open_stack


def _cylinder(shape, radius, center=None, slope=(0.0, 0.0), inner=None):
    """Labels: binder (2) inside ``radius``, sucrose (3) inside ``inner`` (voxels)."""
    nz, ny, nx = shape
    cy, cx = ((ny - 1) / 2, (nx - 1) / 2) if center is None else center
    z, y, x = np.meshgrid(*(np.arange(s, dtype=float) for s in shape), indexing="ij")
    r = np.hypot(y - cy - slope[0] * z, x - cx - slope[1] * z)
    labels = np.where(r < radius, 2, 0).astype(np.uint8)
    if inner is not None:
        labels[r < inner] = 3
    return labels


def test_thesis_element_volumes():
    # 159 slices of 60 um give the thesis's analysed height 9.54 mm; rings of 10 voxels.
    labels = _cylinder((159, 420, 420), radius=205)
    ds = radial_tessellation(labels, 0.06)
    volumes = ds["element_volume_mm3"].values
    # Ch. 4.6: from 0.179 mm3 (first ring; 0.1798 exactly) to 7.013 mm3 (ring 20).
    assert volumes[0] == pytest.approx(np.pi * 0.6**2 / 20 * 9.54 / 3)
    assert round(volumes[0], 3) == 0.180 and int(volumes[0] * 1000) == 179
    assert volumes[-1] == pytest.approx(7.013, abs=5e-4)
    # Linear growth with the ring index: V_i = V_1 (2i - 1).
    i = np.arange(1, 21)
    assert np.allclose(volumes, volumes[0] * (2 * i - 1))
    # A full cylinder: voxel volume over nominal volume per ring tends to 1.
    ring_coverage = ds["coverage"].mean(("disc", "sector")).values
    assert np.allclose(ring_coverage[2:], 1.0, atol=0.02)
    assert ds.sizes == {"phase": 4, "disc": 3, "sector": 20, "ring": 20, "ring_edge": 21}
    assert ds["ring_edge_mm"].values[-1] == pytest.approx(12.0)
    for name in ("volume_fraction", "element_volume_mm3", "ring_edge_mm"):
        assert "units" in ds[name].attrs and "long_name" in ds[name].attrs


def test_known_radial_fractions_with_offset_and_tilt():
    shape = (30, 96, 96)
    center, slope = (50.3, 44.8), (0.02, -0.03)
    labels = _cylinder(shape, radius=40, center=center, slope=slope, inner=20)
    ds = radial_tessellation(
        labels, 0.01, n_discs=3, n_sectors=8, ring_width_mm=0.05, r_max_mm=0.4
    )
    axis = SpecimenAxis(tuple(ds.attrs["axis_center_yx"]), tuple(ds.attrs["axis_slope_yx"]))
    assert np.allclose(axis.center_yx, center, atol=0.05)
    assert np.allclose(axis.slope_yx, slope, atol=0.003)
    sucrose = ds["volume_fraction"].sel(phase="sucrose")
    binder = ds["volume_fraction"].sel(phase="binder")
    # Rings 1-4 (r < 0.2 mm = 20 voxels) are all sucrose, rings 5-8 all binder.
    assert np.allclose(sucrose.sel(ring=[1, 2, 3]).values, 1.0)
    assert np.allclose(binder.sel(ring=[6, 7]).values, 1.0)
    assert float(sucrose.sel(ring=4).mean()) > 0.9
    total = ds["volume_fraction"].sum("phase")
    assert np.allclose(total.values, 1.0)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_fractions_sum_to_one_and_mean_matches(seed):
    rng = np.random.default_rng(seed)
    labels = _cylinder((9, 64, 64), radius=30)
    inside = labels > 0
    labels[inside] = rng.integers(1, 5, size=int(inside.sum()))
    ds = radial_tessellation(
        labels, 0.01, n_sectors=6, ring_width_mm=0.05, r_max_mm=0.3, axis=(31.5, 31.5)
    )
    vf = ds["volume_fraction"]
    assert np.allclose(vf.sum("phase").values, 1.0)
    assert np.allclose(ds["mean_volume_fraction"].values, vf.mean("sector").values)
    assert np.allclose(ds["std_volume_fraction"].values, vf.std("sector", ddof=1).values)
    # Voxel counts over all elements: every voxel within r_max counted once.
    z, y, x = np.meshgrid(*(np.arange(s) for s in labels.shape), indexing="ij")
    within = np.hypot(y - 31.5, x - 31.5) < 30
    assert int(ds["specimen_voxels"].sum()) == int((within & inside).sum())


def test_lazy_stack_equals_array(tmp_path):
    rng = np.random.default_rng(1)
    labels = _cylinder((40, 64, 64), radius=28)
    labels[labels > 0] = rng.integers(1, 5, size=int((labels > 0).sum()))
    tifffile.imwrite(tmp_path / "labels.tif", labels, compression="zlib")
    stack = open_stack(tmp_path / "labels.tif", voxel_size_um=10)
    geometry = {"n_sectors": 4, "ring_width_mm": 0.05, "r_max_mm": 0.25}
    a = radial_tessellation(labels, 0.01, **geometry)
    b = radial_tessellation(stack, stack.voxel_size_mm, **geometry)
    assert np.array_equal(a["volume_fraction"].values, b["volume_fraction"].values, equal_nan=True)


def test_fit_axis_ignores_outlier_slices():
    labels = _cylinder((40, 64, 64), radius=20, center=(30.0, 33.0))
    labels[7, :, :40] = 0  # a chipped slice pulls its centroid away
    centroids, areas = slice_centroids(labels)
    axis = fit_axis(centroids)
    assert np.allclose(axis.center_yx, (30.0, 33.0), atol=0.05)
    assert np.allclose(axis.slope_yx, 0.0, atol=1e-3)
    assert areas[7] < areas[8]


def test_off_centre_beyond_field_of_view_raises():
    labels = _cylinder((6, 64, 64), radius=20, center=(12.0, 32.0))
    with pytest.raises(InputError, match="field of view"):
        radial_tessellation(labels, 0.01, ring_width_mm=0.05, r_max_mm=0.2)


def test_empty_labels_raise():
    with pytest.raises(InputError, match="specimen voxels"):
        radial_tessellation(
            np.zeros((6, 32, 32), np.uint8), 0.01, ring_width_mm=0.05, r_max_mm=0.1
        )


def test_ring_width_must_divide_r_max():
    with pytest.raises(InputError, match="integer"):
        radial_tessellation(np.ones((6, 32, 32), np.uint8), 0.01, ring_width_mm=0.07, r_max_mm=0.1)


def test_r_max_defaults_to_whole_rings_over_the_specimen_radius():
    labels = _cylinder((6, 64, 64), radius=27)
    ds = radial_tessellation(labels, 0.01, n_sectors=4, ring_width_mm=0.05, r_max_mm=None)
    assert ds.sizes["ring"] == 6  # radius 0.27 mm -> r_max 0.3 mm
    assert ds["ring_edge_mm"].values[-1] == pytest.approx(0.3)
    assert int(ds["specimen_voxels"].sum()) == np.count_nonzero(labels)


def test_r_max_beyond_field_of_view_names_it():
    labels = _cylinder((6, 64, 64), radius=27)
    with pytest.raises(InputError, match=r"r_max 12 mm exceeds the field of view \(0.32 mm"):
        radial_tessellation(labels, 0.01, ring_width_mm=0.6, r_max_mm=12.0)
