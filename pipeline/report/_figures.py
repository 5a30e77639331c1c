"""Matplotlib figures of the comparison report (thesis Figs 4.6, 4.8, 4.12–4.14, 6.4)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

STATE_STYLE = {
    "virgin": {"marker": "o", "color": "tab:blue", "label": "virgin"},
    "aged": {"marker": "s", "color": "tab:red", "label": "after 4 weeks (aged)"},
}
PERCENT = 100.0


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    # a fixed "Software" entry and no date keep the PNG bytes stable across reruns
    fig.savefig(path, dpi=110, metadata={"Software": "compax", "Creation Time": None})
    plt.close(fig)
    return path


def cyclic_curves(
    curves: Mapping[str, pd.DataFrame], states: Mapping[str, str], title: str, path: Path
) -> Path:
    """Cyclic stress–strain curves, one panel per state (as Fig. 4.12)."""
    present = {states[test_id] for test_id in curves}
    order = [s for s in ("virgin", "aged") if s in present]
    fig, axes = plt.subplots(1, len(order), figsize=(5.2 * len(order), 3.8), squeeze=False)
    for ax, state in zip(axes[0], order, strict=True):
        for test_id, curve in curves.items():
            if states[test_id] != state:
                continue
            ax.plot(PERCENT * curve["strain_1"], curve["stress_MPa"], lw=0.6, label=test_id)
        ax.set_title(f"{title}: {STATE_STYLE[state]['label']}")
        ax.set_xlabel("nominal strain (%)")
        ax.set_ylabel("nominal stress (MPa)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path)


def cycle_metrics(
    cycles: Mapping[str, pd.DataFrame], states: Mapping[str, str], title: str, path: Path
) -> Path:
    """Peak and valley stress, cumulative energy and apparent stiffness per cycle.

    Round markers for virgin tests, square markers for aged tests (Figs 4.13–4.14).
    """
    panels = [
        ("peak_stress_MPa", "peak stress (MPa)"),
        ("valley_stress_MPa", "valley stress (MPa)"),
        ("cumulative_energy_MJ_m3", "cumulative dissipated energy (MJ/m³)"),
        ("apparent_stiffness_MPa", "apparent stiffness (MPa)"),
    ]
    fig, axes = plt.subplots(2, 2, figsize=(9.5, 6.6))
    for ax, (column, label) in zip(axes.flat, panels, strict=True):
        for test_id, table in cycles.items():
            style = STATE_STYLE[states[test_id]]
            ax.plot(
                table["cycle"],
                table[column],
                marker=style["marker"],
                color=style["color"],
                ms=4,
                lw=0.8,
                label=f"{test_id} ({style['label']})",
            )
        ax.set_xlabel("cycle")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def monotonic_curves(
    curves: Mapping[str, pd.DataFrame],
    ultimate: Mapping[str, tuple[float | None, float | None]],
    unloading: Mapping[str, pd.DataFrame],
    residual: Mapping[str, float | None],
    levels: Mapping[str, float | None],
    title: str,
    path: Path,
) -> Path:
    """Monotonic curves with ultimate points and the recommended cyclic strain levels
    (Fig. 4.6, Table 4.6), and loading–unloading curves with residual strains (Fig. 4.8)."""
    fig, axes = plt.subplots(1, 2, figsize=(10.4, 3.9))
    ax = axes[0]
    for test_id, curve in curves.items():
        (line,) = ax.plot(PERCENT * curve["strain_1"], curve["stress_MPa"], lw=0.8, label=test_id)
        stress, strain = ultimate.get(test_id, (None, None))
        if stress is not None and strain is not None:
            ax.plot(PERCENT * strain, stress, "v", color=line.get_color(), ms=8)
    _level_lines(ax, levels)
    ax.set_title(f"{title}: monotonic (▼ ultimate strength)")
    ax.set_xlabel("nominal strain (%)")
    ax.set_ylabel("nominal stress (MPa)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax = axes[1]
    for test_id, curve in unloading.items():
        (line,) = ax.plot(PERCENT * curve["strain_1"], curve["stress_MPa"], lw=0.8, label=test_id)
        value = residual.get(test_id)
        if value is not None:
            ax.plot(PERCENT * value, 0.0, "o", color=line.get_color(), ms=6)
    _level_lines(ax, levels)
    ax.set_title(f"{title}: loading–unloading (● residual strain)")
    ax.set_xlabel("nominal strain (%)")
    ax.set_ylabel("nominal stress (MPa)")
    ax.grid(alpha=0.3)
    if unloading:
        ax.legend(fontsize=8)
    return _save(fig, path)


def _level_lines(ax: plt.Axes, levels: Mapping[str, float | None]) -> None:
    styles = {
        "strain_max": ("--", "recommended ε_max,cyclic"),
        "strain_min_upper_bound": ("-.", "upper bound of ε_min,cyclic"),
        "strain_min": (":", "suggested ε_min,cyclic"),
    }
    for key, (style, label) in styles.items():
        value = levels.get(key)
        if value is not None and np.isfinite(value):
            ax.axvline(PERCENT * value, ls=style, color="0.35", lw=1.0, label=label)


def formulation_comparison(
    cycles: Mapping[str, pd.DataFrame], formulation_of: Mapping[str, str], path: Path
) -> Path:
    """Virgin cyclic tests of every formulation side by side: apparent stiffness, peak
    ratio to the first cycle (Fig. 6.4a) and fractional change of the peak (Fig. 6.4b)."""
    fig, axes = plt.subplots(1, 3, figsize=(13.0, 3.8))
    for test_id, table in cycles.items():
        label = f"{formulation_of[test_id]} ({test_id})"
        peaks = table["peak_stress_MPa"].to_numpy()
        axes[0].plot(
            table["cycle"], table["apparent_stiffness_MPa"], marker="o", ms=3, label=label
        )
        axes[1].plot(table["cycle"], peaks / peaks[0], marker="o", ms=3, label=label)
        change = np.abs(np.diff(peaks)) / peaks[:-1]
        axes[2].semilogy(table["cycle"].to_numpy()[1:], change, marker="o", ms=3, label=label)
    axes[0].set_ylabel("apparent stiffness (MPa)")
    axes[1].set_ylabel("peak stress / first peak stress")
    axes[2].set_ylabel("|Δ peak| / previous peak")
    for ax in axes:
        ax.set_xlabel("cycle")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return _save(fig, path)
