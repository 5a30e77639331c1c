"""Quantification accuracy: exact scores on known answers, invariants, a phantom end to end."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline._errors import InputError
from pipeline.ct import (
    PHASES,
    QuantificationAccuracy,
    pool_accuracies,
    radial_tessellation,
    ring_r_max,
    score_phantom,
    score_segmentation,
)
from pipeline.synthetic.phantom import PhantomSpec

VOXEL_MM = 0.01
AXIS = (55.5, 55.5)
GEOMETRY = {"n_discs": 2, "n_sectors": 6, "ring_width_mm": 0.1, "axis": AXIS}


def _score(predicted, truth, **overrides):
    return score_segmentation(predicted, truth, VOXEL_MM, **{**GEOMETRY, **overrides})


def test_truth_against_itself_scores_perfectly(small_labels):
    acc = _score(small_labels, small_labels)
    assert isinstance(acc, QuantificationAccuracy)
    assert np.all(acc.elements["error_pp"] == 0.0)
    assert np.all(acc.rings["error_pp"].fillna(0.0) == 0.0)
    phases = acc.phases.set_index("phase")
    assert list(phases.index) == list(PHASES)
    for column in ("element_mae_pp", "max_ring_error_pp", "rim_error_pp", "trend_pp_per_mm"):
        assert np.all(phases[column] == 0.0), column
    for column in ("recall", "precision", "f1"):
        assert np.all(phases[column] == 1.0), column
    assert acc.volume_error_pct == 0.0
    # Default r_max: whole rings over the true radius (0.475 mm) -> 5 rings, rim ring 5.
    assert acc.rings["ring"].max() == 5
    assert acc.rings.loc[acc.rings["rim"], "ring"].unique().tolist() == [5]


def test_aluminium_lost_gives_the_exact_errors(small_labels):
    predicted = np.where(small_labels == 4, np.uint8(2), small_labels)
    acc = _score(predicted, small_labels)
    truth = radial_tessellation(small_labels, VOXEL_MM, r_max_mm=0.5, **GEOMETRY)
    f_al = truth["volume_fraction"].sel(phase="aluminium").values
    el = acc.elements.set_index(["phase", "disc", "sector", "ring"]).sort_index()
    al = el.loc["aluminium"]["error_pp"].to_numpy().reshape(f_al.shape)
    np.testing.assert_allclose(al, -100.0 * f_al, atol=1e-12)
    binder = el.loc["binder"]["error_pp"].to_numpy().reshape(f_al.shape)
    np.testing.assert_allclose(binder, 100.0 * f_al, atol=1e-12)
    assert np.all(el.loc["sucrose"]["error_pp"] == 0.0)
    phases = acc.phases.set_index("phase")
    assert phases.loc["aluminium", "element_mae_pp"] == pytest.approx(100 * f_al.mean())
    ring_al = acc.rings[acc.rings["phase"] == "aluminium"]["error_pp"].to_numpy()
    expected = -100.0 * truth["mean_volume_fraction"].sel(phase="aluminium").mean("disc")
    np.testing.assert_allclose(ring_al, expected.values, atol=1e-12)
    n_al, n_binder = np.count_nonzero(small_labels == 4), np.count_nonzero(small_labels == 2)
    assert phases.loc["aluminium", "recall"] == 0.0
    assert phases.loc["aluminium", "f1"] == 0.0
    assert phases.loc["binder", "recall"] == 1.0
    assert phases.loc["binder", "precision"] == pytest.approx(n_binder / (n_binder + n_al))
    assert acc.volume_error_pct == 0.0


def test_mask_one_voxel_wide_gives_the_exact_volume_error(small_labels):
    from scipy import ndimage

    inside = small_labels > 0
    grown = ndimage.binary_dilation(inside, structure=np.ones((1, 3, 3), bool))
    predicted = np.where(grown & ~inside, np.uint8(1), small_labels)
    acc = _score(predicted, small_labels)
    n_true, n_more = np.count_nonzero(inside), np.count_nonzero(grown & ~inside)
    assert acc.volume_error_pct == pytest.approx(100.0 * n_more / n_true, rel=1e-12)
    phases = acc.phases.set_index("phase")
    # The extra shell is pore in the rim ring only: interior rings stay exact.
    assert phases.loc["pore", "max_ring_error_pp"] == 0.0
    assert phases.loc["pore", "rim_error_pp"] > 0.0
    assert phases.loc["pore", "recall"] == 1.0


def test_trend_is_the_least_squares_slope():
    # Truth binder; measured: sucrose in a share of each ring growing with the radius.
    z, y, x = np.mgrid[0:4, 0:112, 0:112].astype(float)
    r = np.hypot(y - AXIS[0], x - AXIS[1])
    truth = np.where(r < 49.5, np.uint8(2), np.uint8(0))
    predicted = truth.copy()
    ring = (r // 10).astype(int)
    flip = (truth > 0) & (ring <= 3) & ((x + y + z) % 20 < ring)
    predicted[flip] = 3
    acc = _score(predicted, truth, n_sectors=1, n_discs=1)
    rings = acc.rings[(acc.rings["phase"] == "sucrose") & ~acc.rings["rim"]]
    slope = np.polyfit(rings["ring_center_mm"], rings["error_pp"], 1)[0]
    phases = acc.phases.set_index("phase")
    assert phases.loc["sucrose", "trend_pp_per_mm"] == pytest.approx(slope, rel=1e-12)
    assert phases.loc["sucrose", "trend_pp_per_mm"] > 0


def _perturbed_scores(small_labels, seed, **overrides):
    """Scores of the small phantom with a random share of its voxels relabelled."""
    rng = np.random.default_rng(seed)
    predicted = small_labels.copy()
    change = (small_labels > 0) & (rng.random(small_labels.shape) < 0.1)
    predicted[change] = rng.integers(1, 5, size=int(change.sum()))
    return _score(predicted, small_labels, **overrides)


SUMMARY = ["element_mae_pp", "max_ring_error_pp", "rim_error_pp", "trend_pp_per_mm", "f1"]


def test_pooling_one_phantom_keeps_its_figures(small_labels):
    acc = _perturbed_scores(small_labels, 0)
    pooled = pool_accuracies([acc])
    np.testing.assert_allclose(
        pooled.phases[SUMMARY].to_numpy(), acc.phases[SUMMARY].to_numpy(), rtol=1e-12
    )
    np.testing.assert_allclose(pooled.rings["error_pp"], acc.rings["error_pp"], rtol=1e-12)
    assert pooled.volume_error_pct == pytest.approx(acc.volume_error_pct, rel=1e-12)
    assert pooled.phases["trend_se_pp_per_mm"].isna().all()
    assert pooled.rings["error_se_pp"].isna().all()


def test_pooling_averages_rings_and_takes_the_se_from_the_phantoms(small_labels):
    accs = [_perturbed_scores(small_labels, seed) for seed in (1, 2, 3)]
    pooled = pool_accuracies(accs)
    errors = np.stack([a.rings["error_pp"].to_numpy() for a in accs])
    np.testing.assert_allclose(pooled.rings["error_pp"], errors.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(
        pooled.rings["error_se_pp"], errors.std(axis=0, ddof=1) / np.sqrt(3), rtol=1e-12
    )
    phases = pooled.phases.set_index("phase")
    slopes = np.stack([a.phases["trend_pp_per_mm"].to_numpy() for a in accs])
    # Same rings in every phantom: the slope fitted to all is the mean of the slopes.
    np.testing.assert_allclose(phases["trend_pp_per_mm"], slopes.mean(axis=0), rtol=1e-9)
    np.testing.assert_allclose(
        phases["trend_se_pp_per_mm"], slopes.std(axis=0, ddof=1) / np.sqrt(3), rtol=1e-12
    )
    rings = pooled.rings
    for phase in PHASES:
        mine = rings[(rings["phase"] == phase) & ~rings["rim"]]["error_pp"]
        assert phases.loc[phase, "max_ring_error_pp"] == pytest.approx(mine.abs().max())
        rim = rings[(rings["phase"] == phase) & rings["rim"]]["error_pp"]
        assert phases.loc[phase, "rim_error_pp"] == pytest.approx(float(rim.iloc[0]))
    assert len(pooled.elements) == sum(len(a.elements) for a in accs)
    assert sorted(pooled.elements["phantom"].unique()) == [0, 1, 2]
    volumes = np.array([a.volume_error_pct for a in accs])
    assert pooled.volume_error_pct == pytest.approx(volumes.mean())


def test_pooling_needs_the_same_rings(small_labels):
    with pytest.raises(InputError, match="accuracies"):
        pool_accuracies([])
    coarse = _perturbed_scores(small_labels, 0, ring_width_mm=0.25)
    with pytest.raises(InputError, match="phantom 1"):
        pool_accuracies([_perturbed_scores(small_labels, 0), coarse])


def test_ring_r_max_whole_rings():
    assert ring_r_max(0.475, 0.1) == pytest.approx(0.5)
    assert ring_r_max(0.5, 0.1) == pytest.approx(0.5)
    assert ring_r_max(0.01, 0.25) == pytest.approx(0.25)


def test_write_csv_atomic_tables(tmp_path, small_labels):
    acc = _score(small_labels, small_labels)
    paths = acc.write_csv(tmp_path / "out", {"test": True})
    assert set(paths) == {"elements", "rings", "phases", "specimen"}
    for name, path in paths.items():
        assert path.read_text(encoding="utf-8").startswith("# provenance: ")
        back = pd.read_csv(path, comment="#")
        assert len(back) == len(getattr(acc, name))
    assert not list((tmp_path / "out").glob(".*"))


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    flip=st.floats(0.0, 1.0),
    weights=st.lists(st.floats(0.05, 1.0), min_size=4, max_size=4),
)
def test_invariants(seed, flip, weights):
    rng = np.random.default_rng(seed)
    z, y, x = np.mgrid[0:4, 0:32, 0:32]
    inside = np.hypot(y - 15.5, x - 15.5) < 14
    p = np.array(weights) / np.sum(weights)
    truth = np.where(inside, rng.choice([1, 2, 3, 4], size=inside.shape, p=p), 0).astype(np.uint8)
    predicted = truth.copy()
    change = inside & (rng.random(inside.shape) < flip)
    predicted[change] = rng.integers(1, 5, size=int(change.sum()))
    acc = score_segmentation(
        predicted, truth, 0.01, axis=(15.5, 15.5), n_discs=2, n_sectors=4, ring_width_mm=0.05
    )
    el = acc.elements
    for column in ("true_fraction", "measured_fraction"):
        sums = el.groupby(["disc", "sector", "ring"])[column].sum()
        np.testing.assert_allclose(sums, 1.0, atol=1e-12)
    np.testing.assert_allclose(
        el.groupby(["disc", "sector", "ring"])["error_pp"].sum(), 0, atol=1e-9
    )
    scores = acc.phases[["recall", "precision", "f1"]].to_numpy()
    finite = scores[np.isfinite(scores)]
    assert np.all((finite >= 0) & (finite <= 1 + 1e-12))
    assert np.all(
        acc.phases["f1"] <= np.fmax(acc.phases["recall"], acc.phases["precision"]) + 1e-12
    )
    assert acc.volume_error_pct == 0.0
    if flip == 0.0:
        assert np.all(el["error_pp"] == 0.0)


def test_score_phantom_end_to_end():
    spec = PhantomSpec(shape=(16, 96, 96), diameter_mm=0.75, sucrose_size_um=(60.0, 150.0))
    acc = score_phantom(spec, n_discs=2, n_sectors=4, ring_width_mm=0.1)
    phases = acc.phases.set_index("phase")
    assert acc.rings["ring"].max() == 4  # r_max from the fitted radius (0.375 mm)
    assert np.all(np.isfinite(phases[["element_mae_pp", "trend_pp_per_mm", "f1"]]))
    assert np.all((phases["f1"] > 0) & (phases["f1"] < 1))
    # The global fractions are matched in the mask (to the thresholds' 1e-4).
    measured = acc.elements.groupby("phase")["measured_fraction"].mean()
    assert np.isfinite(measured).all()
    assert abs(acc.volume_error_pct) < 10
