"""Comparison of radial distributions between scans of a specimen (Figs 4.23–4.33).

Each scan's tessellation is taken about its own fitted specimen axis, so the scans are
aligned on the axis (offset and tilt) by construction; sector means do not depend on a
rotation of the specimen about its axis between scans.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr
from scipy import stats

from pipeline._errors import InputError
from pipeline.ct._pictures import pyplot, save_png


def radial_profiles(tessellations: Sequence[xr.Dataset], names: Sequence[str]) -> pd.DataFrame:
    """Tidy table of mean and sector standard deviation per scan, disc, phase and ring.

    Columns: ``scan``, ``disc``, ``phase``, ``ring``, ``r_mm`` (ring mid radius),
    ``volume_fraction_mean``, ``volume_fraction_std``.
    """
    frames = []
    for name, ds in zip(names, tessellations, strict=True):
        mean = ds["mean_volume_fraction"].to_dataframe(name="volume_fraction_mean")
        std = ds["std_volume_fraction"].to_dataframe(name="volume_fraction_std")
        frame = mean.join(std[["volume_fraction_std"]]).reset_index()
        frame["r_mm"] = ds["ring_center_mm"].values[frame["ring"].values - 1]
        frame.insert(0, "scan", name)
        frames.append(
            frame[
                [
                    "scan",
                    "disc",
                    "phase",
                    "ring",
                    "r_mm",
                    "volume_fraction_mean",
                    "volume_fraction_std",
                ]
            ]
        )
    return pd.concat(frames, ignore_index=True)


def _check_geometry(a: xr.Dataset, b: xr.Dataset) -> None:
    for name in ("phase", "disc", "sector", "ring"):
        if a.sizes.get(name) != b.sizes.get(name):
            raise InputError(
                f"tessellations: expected the same {name} count in both scans, got "
                f"{a.sizes.get(name)} and {b.sizes.get(name)}"
            )
    if not np.allclose(a["ring_edge_mm"].values, b["ring_edge_mm"].values):
        raise InputError("tessellations: expected the same ring edges in both scans")


def compare_scans(
    before: xr.Dataset,
    after: xr.Dataset,
    *,
    n_boot: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> pd.DataFrame:
    r"""Difference profiles after − before and which changes exceed scan-to-scan noise.

    Parameters
    ----------
    before, after : xarray.Dataset
        Tessellations (:func:`pipeline.ct.radial_tessellation`) of two scans.
    n_boot : int
        Bootstrap resamples over sectors.
    alpha : float
        False discovery rate over all (disc, phase, ring) tests of the comparison.
    seed : int
        Seed of the bootstrap (results are deterministic).

    Returns
    -------
    pandas.DataFrame
        One row per disc, phase and ring: ``difference`` of the sector means,
        ``standard_error`` (bootstrap), ``ci_low``/``ci_high`` (basic bootstrap 95 % interval),
        ``p_value`` and ``significant``.

    Notes
    -----
    For every element column the :math:`n_s` sector values of each scan are resampled
    with replacement, independently for the two scans, and
    :math:`\Delta^* = \bar f^*_\mathrm{after} - \bar f^*_\mathrm{before}` recorded. The
    bootstrap standard error :math:`s_\Delta` gives :math:`z = \Delta / s_\Delta` and a
    two-sided normal p-value; a change is significant when it passes the
    Benjamini–Hochberg procedure at false discovery rate ``alpha`` over all tests of the
    comparison (3 discs × 4 phases × 20 rings in the thesis geometry), so that the sector
    scatter of the microstructure itself, not a single lucky ring, sets the noise level.
    """
    _check_geometry(before, after)
    fa = before["volume_fraction"].transpose("phase", "disc", "ring", "sector").values
    fb = after["volume_fraction"].transpose("phase", "disc", "ring", "sector").values
    n_sectors = fa.shape[-1]
    rng = np.random.default_rng(seed)
    idx_a = rng.integers(0, n_sectors, size=(n_boot, n_sectors))
    idx_b = rng.integers(0, n_sectors, size=(n_boot, n_sectors))
    diff = np.nanmean(fb, axis=-1) - np.nanmean(fa, axis=-1)
    boot = np.empty((n_boot, *diff.shape))
    for k in range(n_boot):
        boot[k] = np.nanmean(fb[..., idx_b[k]], axis=-1) - np.nanmean(fa[..., idx_a[k]], axis=-1)
    se = np.std(boot, axis=0, ddof=1)
    lo, hi = np.percentile(boot - diff, [97.5, 2.5], axis=0)
    ci_low, ci_high = diff - lo, diff - hi
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where(se > 0, diff / se, np.where(diff == 0, 0.0, np.inf))
    p = 2 * stats.norm.sf(np.abs(z))
    significant = _benjamini_hochberg(p, alpha)
    phases = before["phase"].values
    discs = before["disc"].values
    rings = before["ring"].values
    grid = np.meshgrid(
        np.arange(len(phases)), np.arange(len(discs)), np.arange(len(rings)), indexing="ij"
    )
    frame = pd.DataFrame(
        {
            "disc": discs[grid[1].ravel()],
            "phase": phases[grid[0].ravel()],
            "ring": rings[grid[2].ravel()],
            "r_mm": before["ring_center_mm"].values[grid[2].ravel()],
            "difference": diff.ravel(),
            "standard_error": se.ravel(),
            "ci_low": ci_low.ravel(),
            "ci_high": ci_high.ravel(),
            "p_value": p.ravel(),
            "significant": significant.ravel(),
        }
    )
    return frame.sort_values(["disc", "phase", "ring"], kind="stable").reset_index(drop=True)


def _benjamini_hochberg(p: np.ndarray, alpha: float) -> np.ndarray:
    """Benjamini–Hochberg step-up decisions at false discovery rate ``alpha``."""
    flat = np.where(np.isfinite(p), p, 1.0).ravel()
    order = np.argsort(flat, kind="stable")
    m = flat.size
    passed = flat[order] <= alpha * np.arange(1, m + 1) / m
    decisions = np.zeros(m, dtype=bool)
    if passed.any():
        decisions[order[: np.flatnonzero(passed).max() + 1]] = True
    return decisions.reshape(p.shape)


def save_profiles_png(
    path: str | Path, profiles: pd.DataFrame, phase: str, *, differences=None, title=""
) -> None:
    """Radial profiles of one phase per disc with sector standard deviations (Figs 4.23 ff.).

    With ``differences`` (from :func:`compare_scans`, for the last scan against the first)
    significant rings are marked with a star.
    """
    plt = pyplot()
    data = profiles[profiles["phase"] == phase]
    discs = sorted(data["disc"].unique())
    fig, axes = plt.subplots(
        1, len(discs), figsize=(4.2 * len(discs), 3.6), squeeze=False, sharey=True
    )
    markers = "osd^v<>"
    for ax, disc in zip(axes[0], discs, strict=True):
        for k, (scan, group) in enumerate(data[data["disc"] == disc].groupby("scan", sort=False)):
            ax.errorbar(
                group["r_mm"],
                group["volume_fraction_mean"],
                yerr=group["volume_fraction_std"],
                marker=markers[k % 7],
                ms=3,
                capsize=2,
                lw=0.8,
                label=scan,
            )
        if differences is not None:
            sig = differences[
                (differences["disc"] == disc)
                & (differences["phase"] == phase)
                & differences["significant"]
            ]
            top = data[data["disc"] == disc]["volume_fraction_mean"].max()
            ax.plot(
                sig["r_mm"], np.full(len(sig), top * 1.05), "k*", ms=5, label="significant change"
            )
        ax.set_title(f"disc {disc}", fontsize=9)
        ax.set_xlabel("r (mm)")
    axes[0][0].set_ylabel(f"volume fraction of {phase}")
    axes[0][-1].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    save_png(fig, path)
