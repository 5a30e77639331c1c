"""Streamed four-phase segmentation of a scan (thesis Ch. 4.5, Figs 4.16–4.18).

Three passes over the stack, each slab by slab with a halo, so memory does not grow
with the stack:

1. survey: air threshold, specimen mask per slice (V_VOI, axis), ring profiles, cupping;
2. histogram: preprocess and accumulate the joint histogram of the smoothed gray value
   (1/16 gray level) and the unsmoothed corrected gray value inside the mask;
3. labelling: preprocess again, classify against the fraction-constrained thresholds,
   write the label stack, count phases, feed the tessellation and keep picture slices.

Aluminium (25 µm, ≈ 2.5 voxels) is smeared by partial volume and smoothing, so by
default it is classified on the *unsmoothed* corrected gray value (its fraction still
matched exactly) and only pore < binder < sucrose are thresholded on the smoothed
volume (``method="unsmoothed-al"``); ``method="smoothed"`` thresholds all four phases on
the smoothed volume as CT-Analyser did.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from pipeline._errors import InputError
from pipeline.ct._mask import air_threshold, slice_mask, touches_border
from pipeline.ct._preprocess import (
    PreprocessSettings,
    correct_slice,
    cupping_offset,
    fit_cupping,
    gaussian_smooth,
    ring_profile_sums,
    ring_signal,
    rotation_radius,
    to_gray8,
)
from pipeline.ct._tessellation import PHASES, SpecimenAxis, TessellationAccumulator, fit_axis
from pipeline.ct._thresholds import FractionThresholds, GrayHistogram, fraction_thresholds
from pipeline.ct._thresholds import _splitmix as splitmix

PRIMARY_LEVELS_PER_GRAY = 16
"""Quantisation of the smoothed gray value: 1/16 of an 8-bit gray level."""
_N_PRIMARY = 256 * PRIMARY_LEVELS_PER_GRAY
_N_SCORE = 256
_SALT_AL, _SALT_MAIN = 1, 2
_RING_GROUP = 32
_BORDER_TOLERANCE = 0.02
METHODS = ("unsmoothed-al", "smoothed")

_FRACTION_KEYS = {
    "porosity": "pore",
    "pore": "pore",
    "binder": "binder",
    "sucrose": "sucrose",
    "aluminium": "aluminium",
    "aluminum": "aluminium",
}


def phase_targets(volume_fractions: Mapping[str, float]) -> dict[str, float]:
    """Ordered pore, binder, sucrose, aluminium targets from a mass-balance result.

    Accepts the keys of :func:`pipeline.formulation.volume_fractions` (``porosity``,
    ``binder``, ``sucrose``, ``aluminium``); a missing aluminium means 0.
    """
    out = dict.fromkeys(PHASES, 0.0)
    for key, value in volume_fractions.items():
        if key not in _FRACTION_KEYS:
            raise InputError(
                f"volume fractions: unknown phase {key!r}; expected porosity, binder, "
                "sucrose, aluminium"
            )
        out[_FRACTION_KEYS[key]] = float(value)
    total = sum(out.values())
    if not np.isfinite(total) or abs(total - 1.0) > 1e-6 or min(out.values()) < 0:
        raise InputError(f"volume fractions: expected non-negative values summing to 1, got {out}")
    return out


@dataclass(frozen=True)
class ScanSurvey:
    """Pass-1 result: everything the preprocessing and the VOI need.

    Attributes
    ----------
    air_threshold : float
        Air/material gray value (8-bit scale).
    areas : (Z,) int64 ndarray
        Mask voxels per slice.
    centroids : (Z, 2) float ndarray
        Mask centroid per slice.
    axis : SpecimenAxis
        Fitted specimen axis.
    radius_vox : float
        Specimen radius from the median mask area.
    ring_signals : (G, n_rho) float32 ndarray
        Ring signal of every group of 32 slices.
    cupping_coefficient : float
        b of the cupping model (gray levels).
    voxel_size_mm : float
    """

    air_threshold: float
    areas: np.ndarray
    centroids: np.ndarray
    axis: SpecimenAxis
    radius_vox: float
    ring_signals: np.ndarray
    cupping_coefficient: float
    voxel_size_mm: float

    @property
    def v_voi_mm3(self) -> float:
        """Volume of the VOI (mask voxels × voxel volume)."""
        return float(self.areas.sum()) * self.voxel_size_mm**3

    @property
    def h_voi_mm(self) -> float:
        """Analysed height (slices × voxel size)."""
        return self.areas.size * self.voxel_size_mm

    def record(self) -> dict:
        return {
            "air_threshold": self.air_threshold,
            "axis": self.axis.as_dict(),
            "radius_vox": self.radius_vox,
            "cupping_coefficient": self.cupping_coefficient,
            "v_voi_mm3": self.v_voi_mm3,
            "h_voi_mm": self.h_voi_mm,
        }


def survey_scan(
    stack,
    settings: PreprocessSettings,
    *,
    cupping_coefficient: float | None = None,
    n_samples: int = 12,
) -> ScanSurvey:
    """Pass 1: air threshold, slice masks, axis, ring signals and cupping of a stack.

    Parameters
    ----------
    stack : CTStack or (Z, Y, X) uint8/uint16 array-like
    settings : PreprocessSettings
    cupping_coefficient : float, optional
        Use this cupping coefficient instead of fitting it (e.g. the value of the first
        scan of the specimen, so that all its scans get the same correction).

    Raises
    ------
    pipeline.InputError
        Empty mask, or a specimen that leaves the field of view in more than 2 % of the
        slices.
    """
    nz, ny, nx = stack.shape
    samples = np.unique(np.linspace(0, nz - 1, min(nz, n_samples)).round().astype(int))
    sample_planes = np.stack([to_gray8(np.asarray(stack[int(z)])) for z in samples])
    threshold = air_threshold(sample_planes)
    rho = rotation_radius((ny, nx), settings.rotation_center_yx)
    n_groups = -(-nz // _RING_GROUP)
    ring_signals = np.zeros((n_groups, int(rho.max()) + 1), dtype=np.float32)
    areas = np.zeros(nz, dtype=np.int64)
    centroids = np.full((nz, 2), np.nan)
    border = 0
    rows, cols = np.arange(ny, dtype=float), np.arange(nx, dtype=float)
    for g in range(n_groups):
        z0, z1 = g * _RING_GROUP, min((g + 1) * _RING_GROUP, nz)
        sums = np.zeros(ring_signals.shape[1])
        for k in range(z1 - z0):
            # One slice at a time: the survey's memory does not depend on the group size.
            plane = to_gray8(np.asarray(stack[z0 + k]))
            mask = slice_mask(plane, threshold)
            area = int(mask.sum())
            areas[z0 + k] = area
            if area:
                centroids[z0 + k] = (
                    mask.sum(axis=1) @ rows / area,
                    mask.sum(axis=0) @ cols / area,
                )
                border += touches_border(mask)
            if settings.ring_removal:
                sums += ring_profile_sums(plane, rho)
        if settings.ring_removal:
            ring_signals[g] = ring_signal(sums, z1 - z0, rho, settings)
    if not areas.any():
        raise InputError(
            f"specimen mask is empty (air threshold {threshold:.1f}): expected a specimen "
            "brighter than air in the slices",
            getattr(stack, "path", None),
        )
    if border > _BORDER_TOLERANCE * nz:
        raise InputError(
            f"the specimen touches the edge of the field of view in {border} of {nz} slices: "
            "expected the whole cross-section inside the image (specimen off-centre?)",
            getattr(stack, "path", None),
        )
    axis = fit_axis(centroids)
    radius = float(np.sqrt(np.median(areas[areas > 0]) / np.pi))
    if cupping_coefficient is None:
        cupping_coefficient = 0.0
        if settings.cupping_correction:
            planes = _ring_corrected(sample_planes, samples, ring_signals, rho)
            masks = np.stack([slice_mask(p, threshold) for p in sample_planes])
            centers = np.array([axis.at(z) for z in samples])
            cupping_coefficient = fit_cupping(planes, masks, centers, radius)
    return ScanSurvey(
        air_threshold=threshold,
        areas=areas,
        centroids=centroids,
        axis=axis,
        radius_vox=radius,
        ring_signals=ring_signals,
        cupping_coefficient=float(cupping_coefficient) if settings.cupping_correction else 0.0,
        voxel_size_mm=float(getattr(stack, "voxel_size_mm", np.nan)),
    )


def _ring_corrected(block, z_indices, ring_signals, rho) -> np.ndarray:
    out = block.copy()
    for k, z in enumerate(z_indices):
        out[k] -= ring_signals[int(z) // _RING_GROUP][rho]
    return out


class _Preprocessor:
    """Pure per-slab preprocessing with cached per-slice maps."""

    def __init__(self, stack, survey: ScanSurvey, settings: PreprocessSettings):
        self.stack, self.survey, self.settings = stack, survey, settings
        ny, nx = stack.shape[1:]
        self.rho = rotation_radius((ny, nx), settings.rotation_center_yx)
        self._cup_center = None
        self._cup = None
        self._no_cup = np.zeros((1, 1), dtype=np.float32)

    def _cupping(self, z: int) -> np.ndarray | None:
        if not self.settings.cupping_correction or self.survey.cupping_coefficient == 0.0:
            return None
        center = np.array(self.survey.axis.at(z))
        if self._cup_center is None or np.max(np.abs(center - self._cup_center)) > 0.25:
            self._cup_center = center
            self._cup = cupping_offset(
                self.stack.shape[1:],
                tuple(center),
                self.survey.radius_vox,
                self.survey.cupping_coefficient,
            )
        return self._cup

    def slab(self, z0: int, z1: int):
        """Smoothed, unsmoothed (corrected) gray values and mask of slices z0 … z1 − 1."""
        nz = self.stack.shape[0]
        halo = self.settings.halo if self.settings.smoothing_sigma_vox > 0 else 0
        h0, h1 = max(z0 - halo, 0), min(z1 + halo, nz)
        raw = to_gray8(np.asarray(self.stack[h0:h1]))
        masks = np.stack(
            [slice_mask(raw[z - h0], self.survey.air_threshold) for z in range(z0, z1)]
        )
        corrected = raw
        no_rings = np.zeros(self.survey.ring_signals.shape[1], dtype=np.float32)
        for k in range(h1 - h0):
            z = h0 + k
            ring = self.survey.ring_signals[z // _RING_GROUP]
            cup = self._cupping(z)
            correct_slice(
                corrected[k],
                self.rho,
                ring if self.settings.ring_removal else no_rings,
                self._no_cup if cup is None else cup,
                cup is not None,
            )
        own = (z0 - h0, z1 - h0)
        smoothed = gaussian_smooth(corrected, self.settings.smoothing_sigma_vox, keep=own)
        return smoothed, corrected[own[0] : own[1]], masks


@numba.njit(cache=True, parallel=True)
def _quantise(smoothed, unsmoothed):
    """Smoothed value in 1/16 gray levels (uint16) and unsmoothed gray level (uint8)."""
    nz, ny, nx = smoothed.shape
    primary = np.empty((nz, ny, nx), dtype=np.uint16)
    score = np.empty((nz, ny, nx), dtype=np.uint8)
    top_p = float(_N_PRIMARY - 1)
    for z in numba.prange(nz):
        for y in range(ny):
            for x in range(nx):
                p = np.rint(smoothed[z, y, x] * PRIMARY_LEVELS_PER_GRAY)
                primary[z, y, x] = np.uint16(min(max(p, 0.0), top_p))
                s = np.rint(unsmoothed[z, y, x])
                score[z, y, x] = np.uint8(min(max(s, 0.0), 255.0))
    return primary, score


@numba.njit(cache=True, parallel=True)
def _joint_histogram(primary, score, mask, n_primary, n_score, n_threads):
    nz = primary.shape[0]
    local = np.zeros((n_threads, n_primary, n_score), dtype=np.int64)
    for t in numba.prange(n_threads):
        for z in range(t, nz, n_threads):
            for y in range(primary.shape[1]):
                for x in range(primary.shape[2]):
                    if mask[z, y, x]:
                        local[t, primary[z, y, x], score[z, y, x]] += 1
    return local.sum(axis=0)


def scan_histogram(stack, survey: ScanSurvey, settings: PreprocessSettings, *, slab: int = 4):
    """Pass 2: joint histogram ``H[smoothed level, unsmoothed level]`` inside the mask.

    Returns
    -------
    (4096, 256) int64 ndarray
        Smoothed gray value in 1/16 gray levels × unsmoothed gray value in gray levels.
    """
    pre = _Preprocessor(stack, survey, settings)
    hist = np.zeros((_N_PRIMARY, _N_SCORE), dtype=np.int64)
    for z0 in range(0, stack.shape[0], slab):
        z1 = min(z0 + slab, stack.shape[0])
        smoothed, unsmoothed, masks = pre.slab(z0, z1)
        primary, score = _quantise(smoothed, unsmoothed)
        hist += _joint_histogram(
            primary, score, masks, _N_PRIMARY, _N_SCORE, numba.get_num_threads()
        )
    return hist


@dataclass(frozen=True)
class ScanThresholds:
    """Fraction-constrained thresholds of one scan.

    Attributes
    ----------
    method : str
        ``"unsmoothed-al"`` or ``"smoothed"``.
    main : FractionThresholds
        Thresholds on the smoothed gray value (1/16 levels; secondary key the unsmoothed
        value): pore < binder < sucrose (< aluminium for ``"smoothed"``).
    aluminium : FractionThresholds or None
        Aluminium cut on the unsmoothed gray value (secondary key the smoothed value).
    targets : dict
        Target fraction per phase.
    """

    method: str
    main: FractionThresholds
    aluminium: FractionThresholds | None
    targets: dict[str, float] = field(default_factory=dict)

    def table(self):
        """Table 4.7-like DataFrame: target, expected fraction and 8-bit range per phase."""
        import pandas as pd

        rows = []
        main = self.main.as_frame().set_index("phase")
        scale = self.main.n_voxels
        total = scale + (0 if self.aluminium is None else 0)
        for phase in PHASES:
            if phase in main.index:
                row = main.loc[phase]
                share = row["achieved_fraction"] * scale / total
                if self.aluminium is not None:
                    share = row["achieved_fraction"] * (1 - self.targets["aluminium"])
                rows.append(
                    {
                        "phase": phase,
                        "gray_value": "smoothed",
                        "target_fraction": self.targets[phase],
                        "threshold_fraction": share,
                        "lower_threshold": row["lower_threshold"] / PRIMARY_LEVELS_PER_GRAY,
                        "upper_threshold": row["upper_threshold"] / PRIMARY_LEVELS_PER_GRAY,
                        "range_8bit": _range(row),
                    }
                )
            elif self.aluminium is not None:
                al = self.aluminium.as_frame().set_index("phase").loc["aluminium"]
                rows.append(
                    {
                        "phase": phase,
                        "gray_value": "unsmoothed",
                        "target_fraction": self.targets[phase],
                        "threshold_fraction": al["achieved_fraction"],
                        "lower_threshold": al["lower_threshold"],
                        "upper_threshold": np.inf,
                        "range_8bit": _range(al),
                    }
                )
        return pd.DataFrame(rows)

    def record(self) -> dict:
        out = {
            "method": self.method,
            "main_keys": [list(k) for k in self.main.keys],
            "main_phases": list(self.main.phases),
        }
        if self.aluminium is not None:
            out["aluminium_key"] = list(self.aluminium.keys[0])
        return out


def _range(row) -> str:
    return f"{int(row['range_8bit_first'])}-{int(row['range_8bit_last'])}"


def scan_thresholds(
    hist: np.ndarray, targets: Mapping[str, float], *, method: str = "unsmoothed-al"
) -> ScanThresholds:
    r"""Fraction-constrained thresholds from the joint histogram of pass 2.

    Parameters
    ----------
    hist : (4096, 256) int64 ndarray
        From :func:`scan_histogram`.
    targets : mapping
        Volume fractions (keys as :func:`phase_targets` accepts).
    method : {"unsmoothed-al", "smoothed"}

    Notes
    -----
    ``"unsmoothed-al"``: the aluminium cut is the lexicographic key
    :math:`(g_u, g_s, h_1)` (unsmoothed, smoothed, tie hash) above which a fraction
    :math:`f_\mathrm{Al}` of the VOI lies; the remaining histogram (the expected share
    of the cut bin kept) is then split into pore < binder < sucrose with fractions
    :math:`f_p / (1 - f_\mathrm{Al})` … by keys :math:`(g_s, g_u, h_2)` with an
    independent tie hash :math:`h_2`.
    """
    if method not in METHODS:
        raise InputError(f"method: expected one of {METHODS}, got {method!r}")
    targets = phase_targets(targets)
    hist = np.asarray(hist, dtype=np.float64)
    if hist.sum() <= 0:
        raise InputError("histogram: the VOI is empty; expected specimen voxels")
    if method == "smoothed" or targets["aluminium"] == 0.0:
        main = fraction_thresholds(
            GrayHistogram(hist, PRIMARY_LEVELS_PER_GRAY),
            {p: targets[p] for p in PHASES},
        )
        return ScanThresholds("smoothed" if method == "smoothed" else method, main, None, targets)
    f_al = targets["aluminium"]
    al = fraction_thresholds(GrayHistogram(hist.T, 1.0), {"other": 1 - f_al, "aluminium": f_al})
    la, pa, qa = al.keys[0]
    rest = hist.copy()
    if np.isfinite(la):
        la, pa = int(la), int(pa)
        rest[:, la + 1 :] = 0.0
        rest[pa + 1 :, la] = 0.0
        rest[pa, la] *= qa
    share = 1.0 - f_al
    main = fraction_thresholds(
        GrayHistogram(rest, PRIMARY_LEVELS_PER_GRAY),
        {p: targets[p] / share for p in ("pore", "binder", "sucrose")},
    )
    return ScanThresholds(method, main, al, targets)


@numba.njit(cache=True, parallel=True)
def _classify(primary, score, mask, start, keys, al_key, use_al):
    nz, ny, nx = primary.shape
    out = np.zeros((nz, ny, nx), dtype=np.uint8)
    n_keys = keys.shape[0]
    salt_al = np.uint64(1)
    salt_main = np.uint64(2)
    for z in numba.prange(nz):
        for y in range(ny):
            for x in range(nx):
                if not mask[z, y, x]:
                    continue
                p = float(primary[z, y, x])
                s = float(score[z, y, x])
                index = start + np.uint64((z * ny + y) * nx + x)
                if use_al:
                    if s > al_key[0] or (
                        s == al_key[0]
                        and (
                            p > al_key[1]
                            or (p == al_key[1] and splitmix(index, salt_al) >= al_key[2])
                        )
                    ):
                        out[z, y, x] = 4
                        continue
                phase = 1
                for k in range(n_keys):
                    kp, ks = keys[k, 0], keys[k, 1]
                    if p > kp or (
                        p == kp
                        and (s > ks or (s == ks and splitmix(index, salt_main) >= keys[k, 2]))
                    ):
                        phase += 1
                    else:
                        break
                out[z, y, x] = phase
    return out


@dataclass
class Segmentation:
    """Pass-3 result.

    Attributes
    ----------
    counts : (5,) int64 ndarray
        Voxels per label 0 … 4.
    achieved : dict phase → fraction
        Achieved voxel fractions in the VOI (counted).
    axial_labels, axial_gray : (Z, Y) ndarrays
        Central cross-section along the height through the specimen axis (Figs 4.21–4.22).
    transverse : dict slice → (labels, gray)
        Transverse slices at the middle of each disc.
    tessellation : xarray.Dataset or None
    """

    counts: np.ndarray
    achieved: dict
    axial_labels: np.ndarray
    axial_gray: np.ndarray
    transverse: dict
    tessellation: object = None


def segment_scan(
    stack,
    survey: ScanSurvey,
    settings: PreprocessSettings,
    thresholds: ScanThresholds,
    *,
    labels_path: str | Path | None = None,
    description: str | None = None,
    tessellation: Mapping | None = None,
    labels_out: np.ndarray | None = None,
    slab: int = 4,
    compression_level: int = 1,
) -> Segmentation:
    """Pass 3: classify every voxel, write labels and count phases.

    Parameters
    ----------
    stack, survey, settings, thresholds
        From :func:`pipeline.io.ct_stack.open_stack`, :func:`survey_scan`,
        :func:`scan_thresholds`.
    labels_path : path, optional
        Write the labels as a tiled, zlib-compressed BigTIFF (one page per slice).
    description : str, optional
        TIFF ImageDescription of the first page (provenance JSON).
    tessellation : mapping, optional
        Keyword arguments of :class:`TessellationAccumulator` (geometry); the
        tessellation is then accumulated in the same pass.
    labels_out : (Z, Y, X) uint8 ndarray, optional
        Also store the labels here (small stacks, tests).
    """
    import tifffile

    nz, ny, nx = stack.shape
    pre = _Preprocessor(stack, survey, settings)
    keys = np.array(thresholds.main.keys, dtype=np.float64).reshape(-1, 3)
    use_al = thresholds.aluminium is not None
    al_key = np.array(thresholds.aluminium.keys[0] if use_al else (np.inf,) * 3)
    counts = np.zeros(5, dtype=np.int64)
    axial_labels = np.zeros((nz, ny), dtype=np.uint8)
    axial_gray = np.zeros((nz, ny), dtype=np.float32)
    disc_middles = {int((2 * d + 1) * nz // 6) for d in range(3)}
    transverse = {}
    accumulator = None
    if tessellation is not None:
        accumulator = TessellationAccumulator(
            stack.shape, survey.voxel_size_mm, survey.axis, **dict(tessellation)
        )
    writer = None
    if labels_path is not None:
        writer = tifffile.TiffWriter(labels_path, bigtiff=True)
    try:
        for z0 in range(0, nz, slab):
            z1 = min(z0 + slab, nz)
            smoothed, unsmoothed, masks = pre.slab(z0, z1)
            primary, score = _quantise(smoothed, unsmoothed)
            labels = _classify(
                primary, score, masks, np.uint64(z0 * ny * nx), keys, al_key, use_al
            )
            counts += np.bincount(labels.ravel(), minlength=5)[:5]
            for k, z in enumerate(range(z0, z1)):
                column = int(round(survey.axis.at(z)[1]))
                axial_labels[z] = labels[k, :, column]
                axial_gray[z] = smoothed[k, :, column]
                if z in disc_middles:
                    transverse[z] = (labels[k].copy(), smoothed[k].copy())
            if accumulator is not None:
                accumulator.add(z0, labels)
            if labels_out is not None:
                labels_out[z0:z1] = labels
            if writer is not None:
                for k, plane in enumerate(labels):
                    writer.write(
                        plane,
                        compression="zlib",
                        compressionargs={"level": compression_level},
                        tile=(256, 256) if min(ny, nx) >= 256 else None,
                        description=description if z0 + k == 0 else None,
                        metadata=None,
                        maxworkers=2,
                        contiguous=False,
                    )
    finally:
        if writer is not None:
            writer.close()
    inside = counts[1:].sum()
    achieved = dict(zip(PHASES, (counts[1:] / inside).tolist(), strict=True))
    return Segmentation(
        counts=counts,
        achieved=achieved,
        axial_labels=axial_labels,
        axial_gray=axial_gray,
        transverse=dict(sorted(transverse.items())),
        tessellation=None if accumulator is None else accumulator.dataset(),
    )


def phase_scores(predicted: np.ndarray, truth: np.ndarray):
    """Per-phase recall and precision of a segmentation against ground truth.

    Returns
    -------
    pandas.DataFrame
        Columns ``phase``, ``recall`` (TP / true voxels), ``precision`` (TP / predicted
        voxels), ``true_fraction`` and ``predicted_fraction`` (within the true specimen).
    """
    import pandas as pd

    if predicted.shape != truth.shape:
        raise InputError(f"labels: expected equal shapes, got {predicted.shape}, {truth.shape}")
    confusion = np.bincount(
        truth.ravel().astype(np.int64) * 5 + predicted.ravel(), minlength=25
    ).reshape(5, 5)
    inside = confusion[1:, :].sum()
    rows = []
    for label, phase in enumerate(PHASES, start=1):
        tp = confusion[label, label]
        true_n, pred_n = confusion[label].sum(), confusion[:, label].sum()
        rows.append(
            {
                "phase": phase,
                "recall": tp / true_n if true_n else np.nan,
                "precision": tp / pred_n if pred_n else np.nan,
                "true_fraction": true_n / inside,
                "predicted_fraction": confusion[1:, label].sum() / inside,
            }
        )
    return pd.DataFrame(rows)
