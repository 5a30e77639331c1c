"""Streamed four-phase segmentation of a scan (thesis Ch. 4.5, Figs 4.16–4.18).

Three passes over the stack, chunk by chunk (32 slices with a halo), so memory does not
grow with the stack:

1. survey: air threshold, specimen mask per slice (kept as row runs: V_VOI, axis), ring
   profiles, cupping;
2. histogram: correct and smooth, accumulate the joint histogram of the smoothed gray
   value (1/4 gray level) and the unsmoothed corrected gray value inside the mask;
3. labelling: correct and smooth again, classify against the fraction-constrained
   thresholds, write the label stack, count phases and tessellation elements, keep the
   picture slices.

Passes 2 and 3 are one fused kernel each (:mod:`pipeline.ct._stream`); their chunks are
independent and run on a ``dask.distributed`` cluster when a client is given.

Aluminium (25 µm, ≈ 2.5 voxels) is smeared by partial volume and smoothing, so by
default it is classified on the *unsmoothed* corrected gray value (its fraction still
matched exactly) and only pore < binder < sucrose are thresholded on the smoothed
volume (``method="unsmoothed-al"``); ``method="smoothed"`` thresholds all four phases on
the smoothed volume as CT-Analyser did.
"""

from __future__ import annotations

from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from pipeline._errors import InputError
from pipeline.ct._distributed import histogram_on_cluster, labels_on_cluster
from pipeline.ct._mask import MaskRuns, air_threshold, coarse_factor, specimen_runs, survey_planes
from pipeline.ct._preprocess import (
    PreprocessSettings,
    fit_cupping,
    ring_signal,
    rotation_radius,
    to_gray8,
)
from pipeline.ct._soft import (
    FIXED_POINT,
    MaterialHistogram,
    SoftBinning,
    SoftFractionModel,
    SoftFractionOptions,
    fit_soft_fractions,
    fit_specimen_edge,
)
from pipeline.ct._stream import (
    CHUNK,
    N_PRIMARY,
    N_SCORE,
    PRIMARY_LEVELS_PER_GRAY,
    ChunkEngine,
    ElementMaps,
    label_and_write,
)
from pipeline.ct._tessellation import PHASES, SpecimenAxis, TessellationAccumulator, fit_axis
from pipeline.ct._thresholds import FractionThresholds, GrayHistogram, fraction_thresholds
from pipeline.io.ct_labels import label_writer
from pipeline.io.ct_slabs import SlabReader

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
        Gray value of the specimen edge, the mask level (8-bit scale,
        :func:`pipeline.ct.air_threshold`).
    areas : (Z,) int64 ndarray
        Mask voxels per slice (the envelope: open surface pores included).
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
    mask : MaskRuns
        Specimen mask of every slice (row runs).
    """

    air_threshold: float
    areas: np.ndarray
    centroids: np.ndarray
    axis: SpecimenAxis
    radius_vox: float
    ring_signals: np.ndarray
    cupping_coefficient: float
    voxel_size_mm: float
    mask: MaskRuns | None = None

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
    progress: bool | None = None,
) -> ScanSurvey:
    """Pass 1: air threshold, slice masks, axis, ring signals and cupping of a stack.

    Every slice is read once: one fused kernel gives its block-mean grid and ring-profile
    sums, the mask is built on the grid, refined at full resolution in the boundary band,
    completed to the specimen's envelope (the pores open to the surface included, as in
    the bulk volume V of Ch. 4.5; :func:`pipeline.ct._mask.envelope_runs`) and kept as
    row runs (:class:`MaskRuns`) for the later passes.

    Parameters
    ----------
    stack : CTStack or (Z, Y, X) uint8/uint16 array-like
    settings : PreprocessSettings
    cupping_coefficient : float, optional
        Use this cupping coefficient rather than fitting it (e.g. the value of the first
        scan of the specimen, so that all its scans get the same correction).
    progress : bool, optional
        Show a progress bar (default: when stderr is a terminal).

    Raises
    ------
    pipeline.InputError
        Empty mask, or a specimen that leaves the field of view in more than 2 % of the
        slices.
    """
    nz, ny, nx = stack.shape
    dtype = np.dtype(getattr(stack, "dtype", np.asarray(stack[0]).dtype))
    if dtype not in (np.uint8, np.uint16):
        raise InputError(f"gray values: expected uint8 or uint16, got {dtype}")
    scale = 1.0 if dtype == np.uint8 else 1.0 / 256.0
    samples = np.unique(np.linspace(0, nz - 1, min(nz, n_samples)).round().astype(int))
    sample_raw = np.stack([np.asarray(stack[int(z)]) for z in samples])
    threshold = air_threshold(sample_raw)
    rho = rotation_radius((ny, nx), settings.rotation_center_yx)
    n_rho = int(rho.max()) + 1
    b = coarse_factor((ny, nx))
    n_groups = -(-nz // CHUNK)
    ring_signals = np.zeros((n_groups, n_rho), dtype=np.float32)
    row_counts = np.zeros(nz * ny, dtype=np.int64)
    all_starts, all_stops = [], []
    areas = np.zeros(nz, dtype=np.int64)
    centroids = np.full((nz, 2), np.nan)
    border = 0
    rho_counts = np.bincount(rho.ravel(), minlength=n_rho)
    reader = SlabReader(stack, min(CHUNK, nz), dtype)
    try:
        with ThreadPoolExecutor(numba.get_num_threads()) as pool:
            for g in _progress(range(n_groups), "survey", progress):
                z0, z1 = g * CHUNK, min((g + 1) * CHUNK, nz)
                raw = reader.read(z0, z1, ahead=(z1, min(z1 + CHUNK, nz)))
                coarse, sums = survey_planes(raw, scale, b, rho, n_rho, settings.ring_removal)
                runs = list(
                    pool.map(
                        specimen_runs, raw, coarse, [scale] * (z1 - z0), [threshold] * (z1 - z0)
                    )
                )
                for k, (counts, starts, stops) in enumerate(runs):
                    z = z0 + k
                    row_counts[z * ny : (z + 1) * ny] = counts
                    all_starts.append(starts)
                    all_stops.append(stops)
                    area, cy, cx, edge = _run_moments(counts, starts, stops, nx)
                    areas[z] = area
                    if area:
                        centroids[z] = (cy, cx)
                        border += edge
                if settings.ring_removal:
                    ring_signals[g] = ring_signal(
                        sums.sum(axis=0), z1 - z0, rho, settings, rho_counts=rho_counts
                    )
    finally:
        reader.close()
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
    mask = MaskRuns(stack.shape, row_counts, np.concatenate(all_starts), np.concatenate(all_stops))
    axis = fit_axis(centroids)
    radius = float(np.sqrt(np.median(areas[areas > 0]) / np.pi))
    if cupping_coefficient is None:
        cupping_coefficient = 0.0
        if settings.cupping_correction:
            planes = _ring_corrected(sample_raw, samples, ring_signals, rho)
            masks = (mask.slice(int(z)) for z in samples)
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
        mask=mask,
    )


@numba.njit(cache=True)
def _run_moments(counts, starts, stops, nx):
    """Area, centroid (row, column) and whether a slice's runs touch the image edge."""
    area = 0
    sy = 0.0
    sx = 0.0
    edge = False
    i = 0
    ny = counts.size
    for y in range(ny):
        for _ in range(counts[y]):
            n = stops[i] - starts[i]
            area += n
            sy += y * n
            sx += 0.5 * (starts[i] + stops[i] - 1) * n
            if y == 0 or y == ny - 1 or starts[i] == 0 or stops[i] == nx:
                edge = True
            i += 1
    if area == 0:
        return 0, np.nan, np.nan, False
    return area, sy / area, sx / area, edge


def _progress(iterable, what: str, enabled: bool | None):
    from tqdm.auto import tqdm

    return tqdm(
        iterable, desc=f"CT {what}", unit="chunk", disable=None if enabled is None else not enabled
    )


def _ring_corrected(raw, z_indices, ring_signals, rho):
    """Ring-corrected sample slices on the 8-bit scale, one at a time (a generator)."""
    for k, z in enumerate(z_indices):
        yield to_gray8(raw[k]) - ring_signals[int(z) // CHUNK][rho]


def _chunks(nz: int) -> list[tuple[int, int]]:
    return [(z0, min(z0 + CHUNK, nz)) for z0 in range(0, nz, CHUNK)]


def scan_histogram(
    stack,
    survey: ScanSurvey,
    settings: PreprocessSettings,
    *,
    client=None,
    progress=None,
    soft: SoftFractionOptions | None = None,
):
    """Pass 2: joint histogram ``H[smoothed level, unsmoothed level]`` inside the mask.

    Parameters
    ----------
    client : dask.distributed.Client, optional
        Run the chunks as tasks on this cluster (see :mod:`pipeline.ct._distributed`).
    soft : SoftFractionOptions, optional
        Also fit the specimen edge (:func:`pipeline.ct.fit_specimen_edge`) and histogram
        the material gray levels of the soft fractions in the same pass.

    Returns
    -------
    (1024, 256) int64 ndarray
        Smoothed gray value in 1/4 gray levels × unsmoothed gray value in gray levels.
        With ``soft``, the pair ``(H, MaterialHistogram)``.
    """
    engine = ChunkEngine(stack, survey, settings)
    binning = None
    if soft is not None:
        binning = SoftBinning(survey, fit_specimen_edge(engine, survey, soft), soft)
    chunks = _chunks(stack.shape[0])
    if client is not None:
        result = histogram_on_cluster(client, engine, chunks, binning)
    else:
        hist = np.zeros((N_PRIMARY, N_SCORE), dtype=np.int64)
        delta = np.zeros(N_SCORE, dtype=np.int64)
        engine.sequential = True
        try:
            for z0, z1 in _progress(chunks, "histogram", progress):
                part = engine.histogram(z0, z1, binning)
                if binning is None:
                    hist += part
                else:
                    hist += part[0]
                    delta += part[1]
        finally:
            engine.close()
        result = hist if binning is None else (hist, delta)
    if binning is None:
        return result
    hist, delta = result
    return hist, MaterialHistogram.from_pass(hist, delta, binning.edge, soft)


@dataclass(frozen=True)
class ScanThresholds:
    """Fraction-constrained thresholds of one scan.

    Attributes
    ----------
    method : str
        ``"unsmoothed-al"`` or ``"smoothed"``.
    main : FractionThresholds
        Thresholds on the smoothed gray value (1/4 levels; secondary key the unsmoothed
        value): pore < binder < sucrose (< aluminium for ``"smoothed"``).
    aluminium : FractionThresholds or None
        Aluminium cut on the unsmoothed gray value (secondary key the smoothed value).
    targets : dict
        Target fraction per phase.
    soft : SoftFractionModel or None
        The soft thresholds of the tessellation's fractions (:mod:`pipeline.ct._soft`).
    """

    method: str
    main: FractionThresholds
    aluminium: FractionThresholds | None
    targets: dict[str, float] = field(default_factory=dict)
    soft: SoftFractionModel | None = None

    def table(self):
        """Table 4.7-like DataFrame: target, expected fraction and 8-bit range per phase."""
        import pandas as pd

        rows = []
        main = self.main.as_frame().set_index("phase")
        for phase in PHASES:
            if phase in main.index:
                row = main.loc[phase]
                share = row["achieved_fraction"]
                if self.aluminium is not None:
                    # the main keys split the VOI without its aluminium
                    share = share * (1 - self.targets["aluminium"])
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
        if self.soft is not None:
            out["soft"] = self.soft.record()
        return out


def _range(row) -> str:
    return f"{int(row['range_8bit_first'])}-{int(row['range_8bit_last'])}"


def scan_thresholds(
    hist: np.ndarray,
    targets: Mapping[str, float],
    *,
    method: str = "unsmoothed-al",
    soft: MaterialHistogram | None = None,
) -> ScanThresholds:
    r"""Fraction-constrained thresholds from the joint histogram of pass 2.

    Parameters
    ----------
    hist : (1024, 256) int64 ndarray
        From :func:`scan_histogram`.
    targets : mapping
        Volume fractions (keys as :func:`phase_targets` accepts).
    method : {"unsmoothed-al", "smoothed"}
    soft : MaterialHistogram, optional
        From :func:`scan_histogram` with ``soft``: also solve the soft thresholds of the
        tessellation's fractions to the same targets (:func:`pipeline.ct.fit_soft_fractions`).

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
    model = None if soft is None else fit_soft_fractions(soft, targets)
    if method == "smoothed" or targets["aluminium"] == 0.0:
        main = fraction_thresholds(
            GrayHistogram(hist, PRIMARY_LEVELS_PER_GRAY),
            {p: targets[p] for p in PHASES},
        )
        name = "smoothed" if method == "smoothed" else method
        return ScanThresholds(name, main, None, targets, model)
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
    return ScanThresholds(method, main, al, targets, model)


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
        With the soft thresholds of ``thresholds``, its ``volume_fraction`` is the soft
        estimate (:mod:`pipeline.ct._soft`) and ``volume_fraction_hard`` the labels'.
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
    client=None,
    progress: bool | None = None,
) -> Segmentation:
    """Pass 3: classify every voxel, write labels, count phases and tessellation elements.

    When ``thresholds`` holds soft thresholds (:func:`scan_thresholds` with ``soft``) and a
    tessellation is counted, the same pass adds up every voxel's soft phase fractions per
    element, and the tessellation's fractions are that soft estimate; the labels are the
    same either way.

    Parameters
    ----------
    stack, survey, settings, thresholds
        From :func:`pipeline.io.ct_stack.open_stack`, :func:`survey_scan`,
        :func:`scan_thresholds`.
    labels_path : path, optional
        Write the labels: a ``.zarr`` folder (Blosc-zstd, chunks of 32 slices × 512²;
        fast) or a ``.tif`` (tiled, zlib-compressed BigTIFF, one page per slice).
    description : str, optional
        Provenance text stored with the labels (zarr attribute ``provenance`` or the
        TIFF ImageDescription of the first page).
    tessellation : mapping, optional
        Geometry keywords of :func:`radial_tessellation` (``n_discs``, ``n_sectors``,
        ``ring_width_mm``, ``r_max_mm``); the tessellation is counted in the same pass.
    labels_out : (Z, Y, X) uint8 ndarray, optional
        Also store the labels here (small stacks, tests).
    client : dask.distributed.Client, optional
        Run the chunks as tasks on this cluster (labels must then go to a ``.zarr``).
    """
    nz, ny, nx = stack.shape
    engine = ChunkEngine(stack, survey, settings)
    keys = np.array(thresholds.main.keys, dtype=np.float64).reshape(-1, 3)
    use_al = thresholds.aluminium is not None
    al_key = np.array(thresholds.aluminium.keys[0] if use_al else (np.inf,) * 3)
    accumulator, geometry, soft, soft_sums = None, None, None, None
    if tessellation is not None:
        accumulator = TessellationAccumulator(
            stack.shape, survey.voxel_size_mm, survey.axis, **dict(tessellation)
        )
        model = thresholds.soft
        if model is not None:
            soft = (SoftBinning(survey, model.edge, model.options), model.fixed_point_table())
            soft_sums = np.zeros((*accumulator.counts.shape[:2], len(PHASES)), dtype=np.int64)
        geometry = ElementMaps(
            stack.shape,
            survey.voxel_size_mm,
            survey.axis,
            n_discs=accumulator.n_discs,
            n_sectors=accumulator.n_sectors,
            ring_width_mm=accumulator.ring_width_mm,
            r_max_mm=accumulator.n_rings * accumulator.ring_width_mm,
        )
    pictures = _Pictures(stack.shape, survey)
    counts = np.zeros(5, dtype=np.int64)
    chunks = _chunks(nz)
    with label_writer(labels_path, stack.shape, description) as writer:
        passed = (keys, al_key, use_al, geometry, writer, pictures)
        if client is not None:
            results = labels_on_cluster(client, engine, chunks, *passed, soft=soft)
        else:
            engine.sequential = True
            results = (label_and_write(engine, z0, z1, *passed, soft=soft) for z0, z1 in chunks)
        try:
            for (z0, z1), result in zip(
                chunks, _progress(results, "labels", progress), strict=True
            ):
                chunk_counts, tess, picked, labels = result
                counts += chunk_counts
                if soft is not None:
                    tess, chunk_soft = tess
                    soft_sums += chunk_soft
                if accumulator is not None:
                    accumulator.counts += tess
                pictures.merge(picked)
                if labels_out is not None:
                    labels_out[z0:z1] = labels
        finally:
            engine.close()
    inside = counts[1:].sum()
    achieved = dict(zip(PHASES, (counts[1:] / inside).tolist(), strict=True))
    return Segmentation(
        counts=counts,
        achieved=achieved,
        axial_labels=pictures.axial_labels,
        axial_gray=pictures.axial_gray,
        transverse=dict(sorted(pictures.transverse.items())),
        tessellation=_tessellation(accumulator, thresholds.soft, soft_sums),
    )


def _tessellation(accumulator, model, soft_sums):
    """The pass's tessellation: the labels' fractions, or the soft ones with the labels'."""
    if accumulator is None:
        return None
    if soft_sums is None:
        return accumulator.dataset()
    volumes = soft_sums / FIXED_POINT
    return accumulator.dataset(soft_volumes=volumes, soft_record=model.record_json())


class _Pictures:
    """Central section along the height (Figs 4.21–4.22) and transverse slices."""

    def __init__(self, shape, survey: ScanSurvey):
        nz, ny, _ = shape
        self.axis = survey.axis
        self.axial_labels = np.zeros((nz, ny), dtype=np.uint8)
        self.axial_gray = np.zeros((nz, ny), dtype=np.float32)
        self.disc_middles = {int((2 * d + 1) * nz // 6) for d in range(3)}
        self.transverse: dict = {}

    def pick(self, engine, z0, labels, prepared) -> dict:
        picked = {"z0": z0, "axial_labels": [], "axial_gray": [], "transverse": {}}
        for k in range(labels.shape[0]):
            z = z0 + k
            column = int(round(self.axis.at(z)[1]))
            picked["axial_labels"].append(labels[k, :, column].copy())
            picked["axial_gray"].append(engine.corrected(prepared, k, column))
            if z in self.disc_middles:
                picked["transverse"][z] = (labels[k].copy(), engine.corrected(prepared, k))
        return picked

    def merge(self, picked: dict) -> None:
        z0, n = picked["z0"], len(picked["axial_labels"])
        self.axial_labels[z0 : z0 + n] = picked["axial_labels"]
        self.axial_gray[z0 : z0 + n] = picked["axial_gray"]
        self.transverse.update(picked["transverse"])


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
