"""Phantoms: deterministic, at the requested fractions, with the imposed radial gradient."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np

from pipeline.io.ct_stack import open_stack
from pipeline.synthetic.phantom import PhantomSpec, phantom_image, phantom_labels, true_fractions


def test_deterministic_by_seed(small_labels, small_spec):
    assert np.array_equal(phantom_labels(small_spec), small_labels)
    assert not np.array_equal(phantom_labels(replace(small_spec, seed=1)), small_labels)
    a = phantom_image(small_labels, small_spec, noise_seed=3)
    assert np.array_equal(a, phantom_image(small_labels, small_spec, noise_seed=3))
    assert not np.array_equal(a, phantom_image(small_labels, small_spec, noise_seed=4))


def test_fractions_and_geometry(small_labels, small_spec):
    truth = true_fractions(small_labels)
    for phase, target in small_spec.fractions.items():
        assert abs(truth[phase] - target) < 2e-3
    radius_vox = small_spec.diameter_mm * 100 / 2
    area = (small_labels > 0).sum(axis=(1, 2)).mean()
    assert abs(np.sqrt(area / np.pi) - radius_vox) < 0.5
    # Aluminium spheres of 25 um: ~2.5 voxels across, i.e. about 8 voxels each.
    from scipy import ndimage

    _, n = ndimage.label(small_labels == 4)
    assert 4 < (small_labels == 4).sum() / n < 12


def test_core_enrichment_profile():
    spec = PhantomSpec(
        shape=(16, 112, 112), diameter_mm=0.95, sucrose_size_um=(60.0, 150.0), core_enrichment=0.15
    )
    labels = phantom_labels(spec)
    _, y, x = np.meshgrid(*(np.arange(s) for s in labels.shape), indexing="ij")
    r = np.hypot(y - 55.5, x - 55.5) / 47.5
    core, rim = labels[(r < 0.3)], labels[(r > 0.8) & (r < 1)]
    f_core = np.mean(core == 3)
    f_rim = np.mean(rim == 3)
    # f(r) = f + e (1 - 2 r^2): about +0.14 at the core, about -0.1 at the rim.
    assert f_core - spec.fractions["sucrose"] > 0.08
    assert spec.fractions["sucrose"] - f_rim > 0.05
    assert abs(true_fractions(labels)["sucrose"] - spec.fractions["sucrose"]) < 0.01


def test_written_as_nrecon_slices(small_scan, small_labels):
    stack = open_stack(small_scan["slices"])
    assert stack.shape == small_labels.shape and stack.dtype == np.uint8
    assert stack.voxel_size_um == 10.0
    truth = json.loads(small_scan["truth"].read_text())
    assert truth["fractions"] == true_fractions(small_labels)
