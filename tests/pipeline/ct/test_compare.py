"""Scan comparison: an imposed core enrichment is significant, a re-scan is not."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline import InputError
from pipeline.ct import (
    PreprocessSettings,
    compare_scans,
    radial_profiles,
    scan_histogram,
    scan_thresholds,
    segment_scan,
    survey_scan,
)
from pipeline.synthetic.phantom import phantom_image, phantom_labels, true_fractions

GEOMETRY = {"n_discs": 3, "n_sectors": 12, "ring_width_mm": 0.05, "r_max_mm": 0.45}


class _Array:
    """A numpy volume seen through the stack interface (shape, slicing, voxel size)."""

    voxel_size_mm = 0.01

    def __init__(self, volume):
        self.volume = volume
        self.shape = volume.shape

    def __getitem__(self, key):
        return self.volume[key]


def _tessellate(labels, spec, noise_seed):
    stack = _Array(phantom_image(labels, spec, noise_seed))
    settings = PreprocessSettings()
    survey = survey_scan(stack, settings)
    th = scan_thresholds(scan_histogram(stack, survey, settings), true_fractions(labels))
    return segment_scan(stack, survey, settings, th, tessellation=GEOMETRY).tessellation


@pytest.fixture(scope="module")
def scans(small_spec):
    # Grains scaled down with the specimen (as the demo config does) so that an element
    # holds several grains.
    spec = replace(small_spec, shape=(30, 112, 112), sucrose_size_um=(40.0, 90.0))
    before = phantom_labels(spec)
    after = phantom_labels(replace(spec, core_enrichment=0.15))
    return {
        "before": _tessellate(before, spec, 1),
        "rescan": _tessellate(before, spec, 2),
        "loaded": _tessellate(after, spec, 3),
    }


def test_rescan_shows_no_significant_change(scans):
    diff = compare_scans(scans["before"], scans["rescan"], n_boot=400)
    assert not diff["significant"].any()
    assert diff["difference"].abs().max() < 0.1


def test_core_enrichment_is_significant(scans):
    diff = compare_scans(scans["before"], scans["loaded"], n_boot=400)
    sucrose = diff[diff["phase"] == "sucrose"]
    core = sucrose[sucrose["r_mm"] < 0.15]
    # Most core rings of every disc gain sucrose significantly; nothing at the core loses it.
    assert core["significant"].mean() > 0.5
    assert (core.loc[core["significant"], "difference"] > 0).all()
    assert core["difference"].mean() > 0.08


def test_profiles_table(scans):
    profiles = radial_profiles([scans["before"], scans["loaded"]], ["before", "loaded"])
    assert set(profiles["scan"]) == {"before", "loaded"}
    assert len(profiles) == 2 * 3 * 4 * 9
    assert np.all(profiles["volume_fraction_std"].dropna() >= 0)


def test_bootstrap_is_deterministic(scans):
    a = compare_scans(scans["before"], scans["loaded"], n_boot=100, seed=5)
    b = compare_scans(scans["before"], scans["loaded"], n_boot=100, seed=5)
    assert a.equals(b)


def test_mismatched_geometry_raises(scans):
    with pytest.raises(InputError, match="ring"):
        compare_scans(scans["before"], scans["before"].isel(ring=slice(0, 5)))
