"""Quantification accuracy: segmentation + tessellation scored against phantom ground truth.

The numbers of Ch. 4.6 are element fractions of the radial tessellation; this module
measures how far those of a segmentation are from the truth of a phantom
(:mod:`pipeline.synthetic.phantom`), element by element, per ring and voxel by voxel.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline._errors import InputError
from pipeline.ct._segment import phase_scores
from pipeline.ct._tessellation import PHASES, radial_tessellation, rim_ring, ring_r_max


@dataclass(frozen=True)
class QuantificationAccuracy:
    """Errors of a segmentation's tessellation against ground truth (percentage points).

    Attributes
    ----------
    elements : pandas.DataFrame
        One row per phase × disc × sector × ring: ``ring_center_mm``, ``true_fraction``,
        ``measured_fraction`` and ``error_pp`` (measured − true, pp); elements empty in
        either volume are left out.
    rings : pandas.DataFrame
        One row per phase × ring: the fractions averaged over sectors and discs (the
        ``mean_volume_fraction`` of the tessellation, averaged over discs), their
        ``error_pp`` and ``rim`` (:func:`pipeline.ct.rim_ring` of the true coverage).
    phases : pandas.DataFrame
        One row per phase: ``element_mae_pp`` (mean absolute element error),
        ``max_ring_error_pp`` (largest absolute error of the interior rings),
        ``rim_error_pp``, ``trend_pp_per_mm`` (least-squares slope of the interior ring
        errors against the ring mid radius), voxel ``recall``, ``precision``, ``f1``, and
        ``true_fraction``, ``predicted_fraction`` in the true specimen.
    specimen : pandas.DataFrame
        One row: ``true_volume_mm3``, ``mask_volume_mm3`` (labels 1-4 of the
        segmentation) and ``volume_error_pct`` (mask − true, % of true).
    """

    elements: pd.DataFrame
    rings: pd.DataFrame
    phases: pd.DataFrame
    specimen: pd.DataFrame

    @property
    def volume_error_pct(self) -> float:
        """Specimen volume error, % of the true volume."""
        return float(self.specimen["volume_error_pct"].iloc[0])

    def write_csv(
        self, directory: str | Path, record: Mapping[str, Any], *, prefix: str = "accuracy"
    ) -> dict[str, Path]:
        """Write the four tables as ``<prefix>_<table>.csv`` atomically, with provenance.

        Returns the paths under the keys ``elements``, ``rings``, ``phases``, ``specimen``.
        """
        from pipeline.io import write_csv_atomic

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        paths = {}
        for name in ("elements", "rings", "phases", "specimen"):
            paths[name] = directory / f"{prefix}_{name}.csv"
            write_csv_atomic(paths[name], getattr(self, name), record)
        return paths


def _finite_mean(values: np.ndarray, axis: int) -> np.ndarray:
    """Mean of the finite values along ``axis`` (NaN where there are none), silently."""
    ok = np.isfinite(values)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(ok, values, 0.0).sum(axis=axis) / ok.sum(axis=axis)


def _trend(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y on x (NaN with fewer than two finite points)."""
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(x[ok], y[ok], 1)[0])


def score_segmentation(
    predicted,
    truth,
    voxel_size_mm: float,
    *,
    axis,
    n_discs: int,
    n_sectors: int,
    ring_width_mm: float,
    r_max_mm: float | None = None,
    measured=None,
) -> QuantificationAccuracy:
    r"""Score a label volume against the ground-truth labels of the same specimen.

    Parameters
    ----------
    predicted, truth : (Z, Y, X) uint8 ndarray
        Labels 0-4 (0 outside, 1 pore, 2 binder, 3 sucrose, 4 aluminium): the
        segmentation and the truth, on the same grid.
    voxel_size_mm : float
        Voxel edge (mm).
    axis : SpecimenAxis or sequence
        The specimen axis both are tessellated about (the segmentation's fitted axis, so
        that the elements are the ones a user gets).
    n_discs, n_sectors, ring_width_mm, r_max_mm
        Geometry of :func:`pipeline.ct.radial_tessellation`; ``r_max_mm`` by default
        covers the true specimen (:func:`pipeline.ct.ring_r_max` of its radius).
    measured : xarray.Dataset, optional
        The segmentation's tessellation with this geometry, e.g. with the soft fractions
        of ``ct-segment`` (:mod:`pipeline.ct._soft`): its ``volume_fraction`` is scored
        instead of the fractions of ``predicted``'s labels. Voxel scores and the volume
        still come from ``predicted``.

    Notes
    -----
    With :math:`f_{p,e}` the fraction of phase :math:`p` in element :math:`e` (its voxels
    over the element's specimen voxels, Ch. 4.6) of the segmentation and
    :math:`f^*_{p,e}` of the truth, the element error is
    :math:`\varepsilon_{p,e} = 100 (f_{p,e} - f^*_{p,e})` pp, and the ring error
    :math:`\bar\varepsilon_{p,i} = 100 (\bar f_{p,i} - \bar f^*_{p,i})` with
    :math:`\bar f` the mean over the sectors and discs of ring :math:`i`. The trend is
    the least-squares slope of :math:`\bar\varepsilon_{p,i}` against the ring mid radius
    over the interior rings (the rim ring, partly outside the specimen, is scored
    apart). Voxel scores are those of :func:`pipeline.ct.phase_scores`, with
    :math:`F_1 = 2 P R / (P + R)`.
    """
    predicted, truth = np.asarray(predicted), np.asarray(truth)
    if predicted.shape != truth.shape:
        raise InputError(f"labels: expected equal shapes, got {predicted.shape}, {truth.shape}")
    voxel_volume = voxel_size_mm**3
    if r_max_mm is None:
        areas = (truth > 0).sum(axis=(1, 2))
        radius_mm = float(np.sqrt(np.median(areas) / np.pi)) * voxel_size_mm
        r_max_mm = ring_r_max(radius_mm, ring_width_mm)
    geometry = {
        "n_discs": n_discs,
        "n_sectors": n_sectors,
        "ring_width_mm": ring_width_mm,
        "r_max_mm": r_max_mm,
        "axis": axis,
    }
    true = radial_tessellation(truth, voxel_size_mm, **geometry)
    if measured is None:
        measured = radial_tessellation(predicted, voxel_size_mm, **geometry)
    elif measured["volume_fraction"].shape != true["volume_fraction"].shape or not np.allclose(
        measured["ring_edge_mm"].values, true["ring_edge_mm"].values
    ):
        raise InputError(
            "measured: expected a tessellation with the geometry of the scores, got "
            f"{dict(measured['volume_fraction'].sizes)} with ring edges "
            f"{measured['ring_edge_mm'].values.tolist()}"
        )

    f_true = true["volume_fraction"].values
    f_meas = measured["volume_fraction"].values
    centers = true["ring_center_mm"].values
    ph, di, se, ri = np.meshgrid(
        np.arange(len(PHASES)),
        true["disc"].values,
        true["sector"].values,
        np.arange(centers.size),
        indexing="ij",
    )
    ok = np.isfinite(f_true) & np.isfinite(f_meas)
    elements = pd.DataFrame(
        {
            "phase": np.array(PHASES)[ph[ok]],
            "disc": di[ok],
            "sector": se[ok],
            "ring": ri[ok] + 1,
            "ring_center_mm": centers[ri[ok]],
            "true_fraction": f_true[ok],
            "measured_fraction": f_meas[ok],
            "error_pp": 100.0 * (f_meas[ok] - f_true[ok]),
        }
    )

    # Ring means over sectors, then over discs (NaN-aware, as the tessellation's means).
    ring_true = _finite_mean(true["mean_volume_fraction"].values, axis=1)
    ring_meas = _finite_mean(measured["mean_volume_fraction"].values, axis=1)
    true_voxels = true["specimen_voxels"].values.sum(axis=(0, 1))
    rim_flags = rim_ring(np.nanmean(true["coverage"].values, axis=(0, 1)))
    rim = int(np.flatnonzero(rim_flags)[0]) if rim_flags.any() else -1
    rows, summary = [], []
    scores = phase_scores(predicted, truth).set_index("phase")
    for p, phase in enumerate(PHASES):
        error = 100.0 * (ring_meas[p] - ring_true[p])
        for i in range(centers.size):
            rows.append(
                {
                    "phase": phase,
                    "ring": i + 1,
                    "ring_center_mm": centers[i],
                    "true_fraction": ring_true[p, i],
                    "measured_fraction": ring_meas[p, i],
                    "error_pp": error[i],
                    "rim": i == rim,
                }
            )
        interior = ~rim_flags & (true_voxels > 0) & np.isfinite(error)
        recall, precision = scores.loc[phase, "recall"], scores.loc[phase, "precision"]
        f1 = 2 * recall * precision / (recall + precision) if recall + precision > 0 else 0.0
        mine = elements["phase"] == phase
        summary.append(
            {
                "phase": phase,
                "element_mae_pp": float(elements.loc[mine, "error_pp"].abs().mean()),
                "max_ring_error_pp": float(np.max(np.abs(error[interior])))
                if interior.any()
                else float("nan"),
                "rim_error_pp": float(error[rim]) if rim >= 0 else float("nan"),
                "trend_pp_per_mm": _trend(centers[interior], error[interior]),
                "recall": float(recall),
                "precision": float(precision),
                "f1": float(f1),
                "true_fraction": float(scores.loc[phase, "true_fraction"]),
                "predicted_fraction": float(scores.loc[phase, "predicted_fraction"]),
            }
        )
    true_volume = float(np.count_nonzero(truth)) * voxel_volume
    mask_volume = float(np.count_nonzero(predicted)) * voxel_volume
    specimen = pd.DataFrame(
        [
            {
                "true_volume_mm3": true_volume,
                "mask_volume_mm3": mask_volume,
                "volume_error_pct": 100.0 * (mask_volume - true_volume) / true_volume
                if true_volume
                else float("nan"),
            }
        ]
    )
    return QuantificationAccuracy(elements, pd.DataFrame(rows), pd.DataFrame(summary), specimen)


def pool_accuracies(accuracies: Sequence[QuantificationAccuracy]) -> QuantificationAccuracy:
    r"""Scores of independent phantoms taken as one sample: the figures of their mean.

    The issue's ring figures are fractions averaged over the sectors and discs of one
    specimen; averaging the ring errors over n independent phantoms (structure and noise
    drawn anew) is the same estimator with n times the samples, and the spread between
    phantoms gives its standard error, which one phantom cannot.

    Parameters
    ----------
    accuracies : sequence of QuantificationAccuracy
        The scores of n ≥ 1 phantoms with the same tessellation geometry
        (:func:`score_segmentation`).

    Returns
    -------
    QuantificationAccuracy
        ``elements``: all phantoms' elements, with a ``phantom`` column (0 … n − 1).
        ``rings``: per phase × ring the mean ``true_fraction``, ``measured_fraction`` and
        ``error_pp`` over the phantoms, ``error_se_pp`` (their standard error) and
        ``rim`` (the rim ring of any phantom). ``phases``: ``max_ring_error_pp`` and
        ``rim_error_pp`` of the mean ring errors, ``trend_pp_per_mm`` fitted to all
        phantoms' interior ring errors and ``trend_se_pp_per_mm``, ``element_mae_pp``
        over all elements, and the means of the voxel scores and fractions.
        ``specimen``: the mean volumes and ``volume_error_pct``, and
        ``volume_error_se_pct``. Standard errors are NaN for one phantom.

    Raises
    ------
    InputError
        If ``accuracies`` is empty or the phantoms' rings differ.

    Notes
    -----
    With :math:`\varepsilon^{(k)}_{p,i}` the ring error of phase :math:`p` in ring
    :math:`i` of phantom :math:`k` (:func:`score_segmentation`) and :math:`s` the sample
    standard deviation over the phantoms,

    .. math:: \bar\varepsilon_{p,i} = \frac{1}{n} \sum_k \varepsilon^{(k)}_{p,i},
              \qquad \mathrm{SE}(\bar\varepsilon_{p,i}) = s_k(\varepsilon^{(k)}_{p,i})
              / \sqrt{n}.

    The trend :math:`\hat b_p` is the least-squares slope of all
    :math:`\varepsilon^{(k)}_{p,i}` of the interior rings against the ring mid radius
    (with the same rings in every phantom, the mean of the per-phantom slopes
    :math:`b^{(k)}_p`), and :math:`\mathrm{SE}(\hat b_p) = s_k(b^{(k)}_p)/\sqrt{n}`.
    A ring is interior when it is interior in every phantom.
    """
    if not accuracies:
        raise InputError("accuracies: expected the scores of at least one phantom, got none")
    n = len(accuracies)
    keys = ["phase", "ring", "ring_center_mm"]
    layout = accuracies[0].rings[keys]
    for k, acc in enumerate(accuracies[1:], start=1):
        if not acc.rings[keys].equals(layout):
            raise InputError(
                f"accuracies: expected the rings of phantom 0 in every phantom, phantom {k} "
                f"has {acc.rings['ring'].max()} rings with centres "
                f"{sorted(acc.rings['ring_center_mm'].unique().tolist())} mm"
            )

    def se(values: np.ndarray, axis: int = 0) -> np.ndarray:
        if n < 2:
            return np.full(np.delete(values.shape, axis), np.nan)
        return np.std(values, axis=axis, ddof=1) / np.sqrt(n)

    stacked = {
        column: np.stack([acc.rings[column].to_numpy(float) for acc in accuracies])
        for column in ("true_fraction", "measured_fraction", "error_pp")
    }
    rim = np.any(np.stack([acc.rings["rim"].to_numpy(bool) for acc in accuracies]), axis=0)
    rings = layout.copy()
    for column, values in stacked.items():
        rings[column] = values.mean(axis=0)
    rings["error_se_pp"] = se(stacked["error_pp"])
    rings["rim"] = rim
    interior = ~rim & np.all(np.isfinite(stacked["error_pp"]), axis=0)

    per_phantom = [acc.phases.set_index("phase") for acc in accuracies]
    elements = pd.concat(
        [acc.elements.assign(phantom=k) for k, acc in enumerate(accuracies)], ignore_index=True
    )
    centers = layout["ring_center_mm"].to_numpy(float)
    summary = []
    for phase in per_phantom[0].index:
        mine = (layout["phase"] == phase).to_numpy()
        inner, rim_row = mine & interior, mine & rim
        slopes = np.array([p.loc[phase, "trend_pp_per_mm"] for p in per_phantom])
        means = {
            column: float(np.mean([p.loc[phase, column] for p in per_phantom]))
            for column in ("recall", "precision", "f1", "true_fraction", "predicted_fraction")
        }
        error = rings["error_pp"].to_numpy()
        summary.append(
            {
                "phase": phase,
                "element_mae_pp": float(
                    elements.loc[elements["phase"] == phase, "error_pp"].abs().mean()
                ),
                "max_ring_error_pp": float(np.max(np.abs(error[inner])))
                if inner.any()
                else float("nan"),
                "rim_error_pp": float(error[rim_row].mean()) if rim_row.any() else float("nan"),
                "trend_pp_per_mm": _trend(
                    np.tile(centers[inner], n), stacked["error_pp"][:, inner].ravel()
                ),
                "trend_se_pp_per_mm": float(se(slopes)),
                **means,
            }
        )
    volumes = pd.concat([acc.specimen for acc in accuracies], ignore_index=True)
    specimen = volumes.mean().to_frame().T
    specimen["volume_error_se_pct"] = float(se(volumes["volume_error_pct"].to_numpy()))
    return QuantificationAccuracy(elements, rings, pd.DataFrame(summary), specimen)


def score_phantom(
    spec,
    *,
    n_discs: int,
    n_sectors: int,
    ring_width_mm: float,
    r_max_mm: float | None = None,
    noise_seed: int = 0,
    settings=None,
    method: str = "unsmoothed-al",
    fractions: str = "hard",
    soft=None,
) -> QuantificationAccuracy:
    """Segment and tessellate a phantom as ``ct-segment`` + ``ct-tessellate`` do, and score it.

    The phantom (:class:`pipeline.synthetic.phantom.PhantomSpec`) is written as an
    NRecon-style folder, read back, surveyed, thresholded to its true fractions (the
    targets a perfect mass balance gives), labelled and tessellated about the fitted
    axis; then scored with :func:`score_segmentation`.

    Parameters
    ----------
    spec : PhantomSpec
    n_discs, n_sectors, ring_width_mm, r_max_mm
        Tessellation geometry; ``r_max_mm`` by default from the fitted specimen radius,
        as ``ct-tessellate`` takes it.
    noise_seed : int
        Scan noise seed.
    settings : PreprocessSettings, optional
        Preprocessing (default: ``PreprocessSettings()``, the workflow's).
    method : {"unsmoothed-al", "smoothed"}
        Threshold method of :func:`pipeline.ct.scan_thresholds`.
    fractions : {"hard", "soft"}
        Score the labels' fractions or the soft estimate (:mod:`pipeline.ct._soft`).
    soft : SoftFractionOptions, optional
        Settings of the soft estimate (default ``SoftFractionOptions()``).
    """
    if fractions not in ("hard", "soft"):
        raise InputError(f"fractions: expected 'hard' or 'soft', got {fractions!r}")
    return _score_phantom(
        spec,
        (n_discs, n_sectors, ring_width_mm, r_max_mm),
        noise_seed,
        settings,
        method,
        _soft_options(soft) if fractions == "soft" else None,
    )[fractions]


def score_phantom_estimates(
    spec,
    *,
    n_discs: int,
    n_sectors: int,
    ring_width_mm: float,
    r_max_mm: float | None = None,
    noise_seed: int = 0,
    settings=None,
    method: str = "unsmoothed-al",
    soft=None,
) -> dict[str, QuantificationAccuracy]:
    """Scores of the hard labels and of the soft fractions of one segmented phantom.

    The phantom is segmented once, as :func:`score_phantom` does, and its labelling pass
    counts the soft fractions per element as ``ct-segment`` does; both estimates are
    scored against the same truth and elements.

    Parameters
    ----------
    spec, n_discs, n_sectors, ring_width_mm, r_max_mm, noise_seed, settings, method, soft
        As :func:`score_phantom`.

    Returns
    -------
    dict
        :class:`QuantificationAccuracy` of the labels (``"hard"``) and of the soft
        estimate (``"soft"``).
    """
    return _score_phantom(
        spec,
        (n_discs, n_sectors, ring_width_mm, r_max_mm),
        noise_seed,
        settings,
        method,
        _soft_options(soft),
    )


def _soft_options(soft):
    from pipeline.ct._soft import SoftFractionOptions

    return SoftFractionOptions() if soft is None else soft


def _score_phantom(spec, geometry, noise_seed, settings, method, soft) -> dict:
    """Segment a phantom once; scores of the labels and (with ``soft``) the soft estimate."""
    from pipeline.ct._preprocess import PreprocessSettings
    from pipeline.ct._segment import scan_histogram, scan_thresholds, segment_scan, survey_scan
    from pipeline.io.ct_stack import open_stack
    from pipeline.synthetic.phantom import phantom_structure, true_fractions, write_phantom

    n_discs, n_sectors, ring_width_mm, r_max_mm = geometry
    settings = PreprocessSettings() if settings is None else settings
    truth, spheres = phantom_structure(spec)
    with tempfile.TemporaryDirectory(prefix="compax-accuracy-") as tmp:
        paths = write_phantom(
            Path(tmp) / "scan",
            spec,
            name="scan",
            noise_seed=noise_seed,
            labels=truth,
            aluminium_spheres=spheres,
        )
        stack = open_stack(paths["slices"])
        survey = survey_scan(stack, settings, progress=False)
        hist = scan_histogram(stack, survey, settings, progress=False, soft=soft)
        hist, material = (hist, None) if soft is None else hist
        thresholds = scan_thresholds(hist, true_fractions(truth), method=method, soft=material)
        if r_max_mm is None:
            r_max_mm = ring_r_max(survey.radius_vox * survey.voxel_size_mm, ring_width_mm)
        geometry = {
            "n_discs": n_discs,
            "n_sectors": n_sectors,
            "ring_width_mm": ring_width_mm,
            "r_max_mm": r_max_mm,
        }
        predicted = np.zeros(stack.shape, np.uint8)
        seg = segment_scan(
            stack,
            survey,
            settings,
            thresholds,
            labels_out=predicted,
            progress=False,
            tessellation=None if soft is None else geometry,
        )
    estimates = {"hard": None} if soft is None else {"hard": None, "soft": seg.tessellation}
    return {
        name: score_segmentation(
            predicted,
            truth,
            survey.voxel_size_mm,
            axis=survey.axis,
            measured=measured,
            **geometry,
        )
        for name, measured in estimates.items()
    }
