"""Colour-coded slices and gray-value histograms (thesis Figs 4.17, 4.18, 4.21, 4.22)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.ct._tessellation import PHASES

PHASE_COLOURS = np.array(
    [
        [0, 0, 0],  # outside the specimen
        [255, 255, 255],  # pore: white
        [220, 30, 30],  # binder: red
        [40, 170, 60],  # sucrose: green
        [30, 70, 230],  # aluminium: blue
    ],
    dtype=np.uint8,
)
"""RGB colour of labels 0 … 4 (DESIGN.md colour code)."""


def colour_labels(labels: np.ndarray) -> np.ndarray:
    """RGB image of a label slice: pore white, binder red, sucrose green, aluminium blue.

    Parameters
    ----------
    labels : (Y, X) uint8 ndarray
        Labels 0 … 4 (0, outside the specimen, is black).

    Returns
    -------
    (Y, X, 3) uint8 ndarray
    """
    return PHASE_COLOURS[np.clip(labels, 0, 4)]


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: str | Path) -> None:
    """Write a figure as PNG atomically, without a timestamp or software tag, and close it."""
    from pipeline.io import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, metadata={"Software": None})
    pyplot().close(fig)


def save_slices_png(
    path: str | Path,
    images: list[np.ndarray],
    titles: list[str],
    voxel_size_mm: float,
    *,
    suptitle: str = "",
) -> None:
    """Save colour-coded label slices side by side with a phase legend.

    Parameters
    ----------
    images : list of (H, W) uint8 label arrays
    titles : list of str
    voxel_size_mm : float
        For the axis scale in mm.
    """
    plt = pyplot()
    from matplotlib.patches import Patch

    # Panels 4.2 in wide, as tall as the images (a central section is wide and flat), and
    # room below for the axis label and a legend of 4 phases (2 rows under one panel).
    aspect = max(image.shape[0] / image.shape[1] for image in images)
    legend_rows = 1 if len(images) > 1 else 2
    bottom_in, top_in = 0.55 + 0.3 * legend_rows, 0.75
    height = 4.2 * aspect + bottom_in + top_in
    fig, axes = plt.subplots(1, len(images), figsize=(4.2 * len(images), height), squeeze=False)
    for ax, image, title in zip(axes[0], images, titles, strict=True):
        h, w = image.shape
        ax.imshow(
            colour_labels(image),
            extent=(0, w * voxel_size_mm, h * voxel_size_mm, 0),
            interpolation="nearest",
        )
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("mm")
    handles = [
        Patch(facecolor=PHASE_COLOURS[k] / 255, edgecolor="0.5", label=phase)
        for k, phase in enumerate(PHASES, start=1)
    ]
    fig.legend(handles=handles, loc="lower center", ncol=4 // legend_rows, frameon=False)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout(rect=(0, (0.3 * legend_rows + 0.05) / height, 1, 1 - 0.35 / height))
    save_png(fig, path)


def save_histogram_png(
    path: str | Path,
    hist: np.ndarray,
    bounds: list[float],
    *,
    title: str = "",
    levels_per_gray: float = 16.0,
) -> None:
    """Log-scaled VOI histogram with the chosen phase ranges shaded (Fig. 4.17).

    Parameters
    ----------
    hist : (L,) or (L, S) ndarray
        Histogram over primary levels (summed over a secondary axis if 2-D).
    bounds : list of float
        Ascending thresholds in 8-bit gray units between consecutive phases.
    """
    plt = pyplot()
    counts = np.asarray(hist, dtype=float)
    if counts.ndim == 2:
        counts = counts.sum(axis=1)
    gray = np.arange(counts.size) / levels_per_gray
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.semilogy(gray, np.where(counts > 0, counts, np.nan), color="k", lw=0.8)
    edges = [0.0, *[b for b in bounds if np.isfinite(b)], 255.0]
    for k in range(len(edges) - 1):
        colour = PHASE_COLOURS[min(k + 1, 4)] / 255
        ax.axvspan(edges[k], edges[k + 1], color=colour, alpha=0.25, lw=0)
    ax.set_xlim(0, 255)
    ax.set_xlabel("gray value (8-bit scale)")
    ax.set_ylabel("voxels")
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save_png(fig, path)
