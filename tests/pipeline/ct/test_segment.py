"""Streamed segmentation of phantoms: exact fractions, Al recall, masks, preprocessing."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import ndimage

from pipeline import InputError
from pipeline.ct import (
    PreprocessSettings,
    phase_scores,
    scan_histogram,
    scan_thresholds,
    segment_scan,
    survey_scan,
)
from pipeline.ct._preprocess import gaussian_smooth
from pipeline.io.ct_stack import open_stack
from pipeline.synthetic.phantom import phantom_image, phantom_labels, true_fractions


@pytest.fixture(scope="module")
def segmented(small_scan, small_labels):
    stack = open_stack(small_scan["slices"])
    settings = PreprocessSettings()
    survey = survey_scan(stack, settings)
    hist = scan_histogram(stack, survey, settings)
    truth = true_fractions(small_labels)
    out = {}
    for method in ("smoothed", "unsmoothed-al"):
        thresholds = scan_thresholds(hist, truth, method=method)
        labels = np.zeros(stack.shape, np.uint8)
        seg = segment_scan(stack, survey, settings, thresholds, labels_out=labels)
        out[method] = (thresholds, seg, labels)
    return survey, truth, out


@pytest.mark.parametrize("method", ["smoothed", "unsmoothed-al"])
def test_fractions_matched_to_1e4(segmented, method):
    _, truth, out = segmented
    _, seg, labels = out[method]
    counts = np.bincount(labels.ravel(), minlength=5)[1:]
    achieved = counts / counts.sum()
    assert np.max(np.abs(achieved - [truth[p] for p in truth])) <= 1e-4
    assert seg.achieved == pytest.approx(dict(zip(truth, achieved, strict=True)))


def test_aluminium_recall_twice_the_smoothed_threshold(segmented, small_labels):
    _, _, out = segmented
    scores = {m: phase_scores(out[m][2], small_labels).set_index("phase") for m in out}
    base, better = scores["smoothed"], scores["unsmoothed-al"]
    print("\n", base, "\n", better)
    assert better.loc["aluminium", "recall"] >= 2 * base.loc["aluminium", "recall"]
    assert better.loc["aluminium", "precision"] >= 2 * base.loc["aluminium", "precision"]
    # The other phases are not made worse by taking aluminium out first.
    for phase in ("pore", "binder", "sucrose"):
        assert better.loc[phase, "recall"] >= base.loc[phase, "recall"] - 0.02
    assert better.loc["sucrose", "recall"] > 0.7


def test_survey_finds_volume_axis_and_cupping(segmented, small_labels, small_spec):
    survey, _, _ = segmented
    true_volume = (small_labels > 0).sum() * 1e-6
    assert survey.v_voi_mm3 == pytest.approx(true_volume, rel=0.04)
    center = ((small_spec.shape[1] - 1) / 2, (small_spec.shape[2] - 1) / 2)
    assert np.allclose(survey.axis.center_yx, center, atol=0.5)
    assert survey.cupping_coefficient == pytest.approx(small_spec.cupping, abs=3.0)


def test_pictures_and_tables(segmented):
    survey, truth, out = segmented
    thresholds, seg, labels = out["unsmoothed-al"]
    # The axial section runs through the fitted axis column of every slice.
    for z in (0, 15, 31):
        column = int(round(survey.axis.at(z)[1]))
        assert np.array_equal(seg.axial_labels[z], labels[z, :, column])
    assert sorted(seg.transverse) == [5, 16, 26]
    table = thresholds.table()
    assert list(table["phase"]) == list(truth)
    assert table["target_fraction"].tolist() == pytest.approx(list(truth.values()))


def test_slab_smoothing_equals_whole_volume(small_labels, small_spec):
    volume = phantom_image(small_labels, small_spec, 2).astype(np.float32)
    settings = PreprocessSettings(smoothing_sigma_vox=1.2)
    whole = ndimage.gaussian_filter(volume, 1.2, mode="nearest", truncate=4.0)
    h = settings.halo
    for z0 in (0, 9, 24):
        z1 = min(z0 + 8, volume.shape[0])
        lo = max(z0 - h, 0)
        block = gaussian_smooth(volume[lo : min(z1 + h, volume.shape[0])], 1.2)
        assert np.allclose(block[z0 - lo : z1 - lo], whole[z0:z1], atol=1e-4)


def test_ring_removal_reduces_rings(tmp_path, small_labels, small_spec):
    from pipeline.synthetic.phantom import write_phantom

    spec = replace(small_spec, ring_amplitude=15.0, noise_sigma=2.0, n_rings=6, cupping=0.0)
    paths = write_phantom(tmp_path / "r", spec, name="r", labels=small_labels)
    stack = open_stack(paths["slices"])
    clean = phantom_image(small_labels, replace(spec, ring_amplitude=0.0), 0).astype(float)
    inside = small_labels > 0  # outside, negative rings are clipped at gray 0
    for removal in (False, True):
        settings = PreprocessSettings(
            ring_removal=removal, smoothing_sigma_vox=0.0, cupping_correction=False
        )
        survey = survey_scan(stack, settings)
        from pipeline.ct._stream import ChunkEngine

        engine = ChunkEngine(stack, survey, settings)
        unsmoothed = np.stack(
            [engine.corrected(engine._prepare(z, z + 1), 0) for z in range(stack.shape[0])]
        )
        error = np.sqrt(np.mean((unsmoothed - clean)[inside] ** 2))
        if not removal:
            raw_error = error
    assert error < 0.5 * raw_error


def test_empty_mask_raises(tmp_path):
    import tifffile

    tifffile.imwrite(tmp_path / "air.tif", np.full((8, 64, 64), 5, np.uint8))
    stack = open_stack(tmp_path / "air.tif", voxel_size_um=10)
    noise = np.random.default_rng(0).integers(0, 3, size=(8, 64, 64)).astype(np.uint8)
    tifffile.imwrite(tmp_path / "air.tif", noise)
    stack = open_stack(tmp_path / "air.tif", voxel_size_um=10)
    with pytest.raises(InputError, match="mask|field of view"):
        survey_scan(stack, PreprocessSettings())


def test_specimen_beyond_field_of_view_raises(tmp_path, small_spec):
    import tifffile

    spec = replace(small_spec, shape=(8, 112, 112), offset_yx=(0.0, 30.0))
    image = phantom_image(phantom_labels(spec), spec, 0)
    tifffile.imwrite(tmp_path / "off.tif", image)
    stack = open_stack(tmp_path / "off.tif", voxel_size_um=10)
    with pytest.raises(InputError, match="field of view"):
        survey_scan(stack, PreprocessSettings())


def test_sixteen_bit_input_gives_same_labels(tmp_path, small_scan, small_labels):
    import tifffile

    stack8 = open_stack(small_scan["slices"])
    tifffile.imwrite(tmp_path / "v16.tif", stack8[0 : stack8.shape[0]].astype(np.uint16) * 256)
    stack16 = open_stack(tmp_path / "v16.tif", voxel_size_um=10)
    truth = true_fractions(small_labels)
    labels = []
    for stack in (stack8, stack16):
        settings = PreprocessSettings()
        survey = survey_scan(stack, settings)
        th = scan_thresholds(scan_histogram(stack, survey, settings), truth)
        out = np.zeros(stack.shape, np.uint8)
        segment_scan(stack, survey, settings, th, labels_out=out)
        labels.append(out)
    assert np.array_equal(labels[0], labels[1])


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_subsampled_box_mean_equals_scipy_uniform_filter(dtype):
    from pipeline.ct._mask import _box3_every_other, _scale
    from pipeline.ct._preprocess import to_gray8

    plane = (np.random.default_rng(1).random((101, 64)) * 200).astype(dtype)
    expected = ndimage.uniform_filter(to_gray8(plane), size=3)[::2, ::2]
    np.testing.assert_allclose(_box3_every_other(plane, _scale(plane)), expected, rtol=1e-6)


def test_cupping_band_histogram_equals_numpy_binning():
    from pipeline.ct._preprocess import _CUPPING_U_MAX, _band_histogram

    rng = np.random.default_rng(2)
    plane = (rng.random((80, 90)) * 300 - 20).astype(np.float32)
    mask = rng.random((80, 90)) < 0.8
    cy, cx, radius = 41.3, 44.8, 38.0
    hist = np.zeros((12, 256), dtype=np.int64)
    _band_histogram(plane, mask, cy, cx, radius**2, hist)
    u = ((np.arange(80)[:, None] - cy) ** 2 + (np.arange(90)[None, :] - cx) ** 2) / radius**2
    band = np.minimum((u / _CUPPING_U_MAX * 12).astype(int), 11)
    gray = np.clip(np.rint(plane), 0, 255).astype(int)
    keep = mask & (u < _CUPPING_U_MAX)
    expected = np.bincount(band[keep] * 256 + gray[keep], minlength=12 * 256).reshape(12, 256)
    assert np.array_equal(hist, expected)
