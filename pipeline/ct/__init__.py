"""Micro-CT processing: preprocessing, mask, thresholds, segmentation, soft fractions,
tessellation, accuracy, comparison of scans."""

from pipeline.ct._accuracy import (
    QuantificationAccuracy,
    pool_accuracies,
    score_phantom,
    score_phantom_estimates,
    score_segmentation,
)
from pipeline.ct._compare import (
    ComparisonOptions,
    block_sectors,
    compare_scans,
    radial_profiles,
    save_profiles_png,
)
from pipeline.ct._mask import air_threshold, slice_mask
from pipeline.ct._pictures import PHASE_COLOURS, colour_labels, save_histogram_png, save_slices_png
from pipeline.ct._preprocess import PreprocessSettings, gaussian_smooth
from pipeline.ct._segment import (
    ScanSurvey,
    ScanThresholds,
    Segmentation,
    phase_scores,
    phase_targets,
    scan_histogram,
    scan_thresholds,
    segment_scan,
    survey_scan,
)
from pipeline.ct._soft import (
    SoftFractionModel,
    SoftFractionOptions,
    SpecimenEdge,
    fit_soft_fractions,
    fit_specimen_edge,
)
from pipeline.ct._tessellation import (
    PHASES,
    SpecimenAxis,
    TessellationAccumulator,
    fit_axis,
    radial_tessellation,
    rim_ring,
    ring_r_max,
    slice_centroids,
)
from pipeline.ct._thresholds import (
    FractionThresholds,
    GrayHistogram,
    fraction_thresholds,
    tie_hash,
)

__all__ = [
    "PHASES",
    "PHASE_COLOURS",
    "ComparisonOptions",
    "FractionThresholds",
    "GrayHistogram",
    "PreprocessSettings",
    "QuantificationAccuracy",
    "ScanSurvey",
    "ScanThresholds",
    "Segmentation",
    "SoftFractionModel",
    "SoftFractionOptions",
    "SpecimenEdge",
    "SpecimenAxis",
    "TessellationAccumulator",
    "air_threshold",
    "block_sectors",
    "colour_labels",
    "compare_scans",
    "fit_axis",
    "fit_soft_fractions",
    "fit_specimen_edge",
    "fraction_thresholds",
    "gaussian_smooth",
    "phase_scores",
    "phase_targets",
    "pool_accuracies",
    "radial_profiles",
    "radial_tessellation",
    "rim_ring",
    "ring_r_max",
    "save_histogram_png",
    "save_profiles_png",
    "save_slices_png",
    "scan_histogram",
    "scan_thresholds",
    "score_phantom",
    "score_phantom_estimates",
    "score_segmentation",
    "segment_scan",
    "slice_centroids",
    "slice_mask",
    "survey_scan",
    "tie_hash",
]
