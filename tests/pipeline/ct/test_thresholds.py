"""Fraction-constrained thresholds: exact fractions, tie splitting, 8-bit ranges."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline import InputError
from pipeline.ct import GrayHistogram, fraction_thresholds, tie_hash

PHASES = ("pore", "binder", "sucrose", "aluminium")


def _fractions(raw) -> dict:
    f = np.asarray(raw, dtype=float)
    f = f / f.sum()
    return dict(zip(PHASES[: f.size], f, strict=True))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(50, 4000),
    raw=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=4).filter(lambda r: sum(r) > 0.1),
    dtype=st.sampled_from(["uint8", "uint16", "float32"]),
)
def test_array_fractions_exact_to_one_voxel(seed, n, raw, dtype):
    rng = np.random.default_rng(seed)
    if dtype == "float32":
        values = rng.normal(100, 30, size=n).astype(np.float32)
    else:
        hi = 256 if dtype == "uint8" else 65536
        # Few distinct levels: many ties that must be split.
        values = rng.integers(0, hi, size=8)[rng.integers(0, 8, size=n)].astype(dtype)
    fractions = _fractions(raw)
    result = fraction_thresholds(values, fractions)
    for phase, target in fractions.items():
        # Each boundary is rounded to a whole voxel: a phase misses by at most 1/N.
        assert abs(result.achieved[phase] - target) <= 1.0 / n + 1e-12
    counted = np.bincount(result.classify(values), minlength=len(fractions)) / n
    assert np.allclose(counted, list(result.achieved.values()), atol=1e-12)
    finite = result.thresholds[np.isfinite(result.thresholds)]
    assert np.all(np.diff(finite) >= 0)


def test_effective_threshold_splits_a_level():
    # 100 voxels on each level 0..99: 33.5 % below means all of levels 0-32 and half of 33.
    values = np.repeat(np.arange(100, dtype=np.uint8), 100)
    result = fraction_thresholds(values, {"pore": 0.335, "binder": 0.665})
    assert result.thresholds[0] == pytest.approx(33.0)
    assert result.achieved["pore"] == pytest.approx(0.335, abs=1e-12)
    # The nearest integer 8-bit split: levels 0-32 / 33-255 (or 0-33) misses by 0.5 %.
    assert result.ranges_8bit["pore"][0] == 0
    assert result.ranges_8bit["binder"][1] == 255
    assert abs(result.achieved_8bit["pore"] - 0.335) == pytest.approx(0.005)


def test_secondary_key_orders_tied_voxels():
    values = np.full(10, 7, dtype=np.uint8)
    secondary = np.arange(10)[::-1]
    result = fraction_thresholds(values, {"pore": 0.3, "binder": 0.7}, secondary=secondary)
    phase = result.classify(values, secondary)
    # The three voxels with the smallest secondary key go to the lower phase.
    assert set(np.flatnonzero(phase == 0)) == {7, 8, 9}


def test_histogram_matches_thesis_targets_to_1e4():
    # An 8-bit VOI of 2 Mvox with three mixed phases, as Table 4.7 (85-15-05) targets.
    rng = np.random.default_rng(3)
    n = 2_000_000
    levels = np.concatenate(
        [
            rng.normal(15, 8, n // 10),
            rng.normal(60, 15, n // 4),
            rng.normal(170, 30, n // 2),
            rng.normal(250, 4, n - n // 10 - n // 4 - n // 2),
        ]
    )
    values = np.clip(np.rint(levels), 0, 255).astype(np.uint8)
    targets = {"pore": 0.093428, "binder": 0.224780, "sucrose": 0.617609, "aluminium": 0.064183}
    hist = GrayHistogram(np.bincount(values, minlength=256))
    result = fraction_thresholds(hist, targets)
    # Apply the keys to the voxels with the same tie hash a streamed pass would use.
    phase = result.classify(values, np.zeros(n), tie_hash(0, n))
    achieved = np.bincount(phase, minlength=4) / n
    assert np.max(np.abs(achieved - list(targets.values()))) <= 1e-4
    # Integer 8-bit ranges alone cannot do this well (CT-Analyser's ~0.1-0.2 %).
    miss_8bit = max(abs(result.achieved_8bit[p] - targets[p]) for p in targets)
    assert miss_8bit > 10 * np.max(np.abs(achieved - list(targets.values())))
    ranges = [result.ranges_8bit[p] for p in targets]
    assert ranges[0][0] == 0 and ranges[-1][1] == 255
    assert all(a[1] + 1 == b[0] for a, b in zip(ranges[:-1], ranges[1:], strict=True))


def test_tie_hash_is_uniform_and_deterministic():
    h = tie_hash(10**9, 200_000)
    assert np.array_equal(h, tie_hash(10**9, 200_000))
    assert 0.0 <= h.min() and h.max() < 1.0
    counts = np.histogram(h, bins=10, range=(0, 1))[0]
    assert np.all(np.abs(counts - 20_000) < 5 * np.sqrt(20_000))
    assert not np.array_equal(h, tie_hash(10**9, 200_000, salt=1))


@pytest.mark.parametrize(
    "fractions",
    [{"pore": 0.5, "binder": 0.6}, {"pore": -0.1, "binder": 1.1}, {"pore": 1.0}],
)
def test_bad_fractions_raise(fractions):
    with pytest.raises(InputError, match="fractions"):
        fraction_thresholds(np.arange(10), fractions)


def test_empty_values_raise():
    with pytest.raises(InputError, match="at least one voxel"):
        fraction_thresholds(np.array([], dtype=np.uint8), {"pore": 0.5, "binder": 0.5})


def test_unpacks_as_thresholds_and_achieved():
    thresholds, achieved = fraction_thresholds(np.arange(100), {"pore": 0.25, "binder": 0.75})
    assert thresholds.shape == (1,)
    assert achieved == {"pore": 0.25, "binder": 0.75}
