"""Report figures of the contact laws (thesis Figs 2.9 and 3.19-3.21)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from contact._table_3_2 import extreme_lambda_materials  # noqa: E402
from contact.semimechanistic import SemiMechanisticLaw  # noqa: E402
from contact.simple_compression import (  # noqa: E402
    simple_compression_curves as rubber_sphere_curves,
)

__all__ = ["contact_figures", "rubber_sphere_curves"]

# Tatara's rubber sphere (Ch. 1.2, 2.5)
RUBBER = {"E": 1.85, "nu": 0.48, "R": 10.0}
_COLOURS = {1: "black", 2: "tab:red", 3: "tab:green", 4: "tab:blue"}


def _rubber_figure(path: Path) -> dict:
    strain = np.linspace(0.0, 0.4, 81)
    curves = rubber_sphere_curves(strain, **RUBBER)
    fig, (ax_f, ax_a) = plt.subplots(1, 2, figsize=(10, 4))
    for name, values in curves.items():
        style = {"color": "black", "linestyle": "--"} if name == "Hertz" else {}
        if name != "Hertz":
            n = 1 if name == "nonlocal" else int(name[0])
            style = {"color": _COLOURS[n]}
        ax_f.plot(strain, values["force"], label=name, **style)
        ax_a.plot(strain, values["radius"], label=name, **style)
    ax_f.set(xlabel=r"$\gamma/2R$", ylabel=r"$F/\pi R^2$ (MPa)", title="(a) load")
    ax_a.set(xlabel=r"$\gamma/2R$", ylabel=r"$a/R$, $a'/R$", title="(b) contact radius")
    ax_f.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120, metadata={"Software": "compax", "Creation Time": None})
    plt.close(fig)
    return {
        "path": str(path),
        "title": "Rubber sphere in simple compression (Fig. 2.9)",
        "caption": (
            "Load and contact radius against deformation for a rubber sphere (E = 1.85 MPa, "
            "nu = 0.48, R = 10 mm) between rigid plates: Hertz (dashed), nonlocal formulation "
            "(black), and contact-radius plus 2-, 3- and 4-term curvature corrections (red, "
            "green, blue)."
        ),
    }


def _semimechanistic_figure(path: Path, loading: str) -> dict:
    R = 10.0
    stop = {"SC": 0.5, "DC": 0.48, "HC": 0.195}[loading]
    strain = np.linspace(0.0, stop, 600)[1:]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for (E, nu, sigma_y), style in zip(
        extreme_lambda_materials(loading), ("--", "-"), strict=True
    ):
        law = SemiMechanisticLaw(E, nu, sigma_y, R, loading)
        a, H, P, _ = law.evaluate(2.0 * R * strain)
        label = rf"$\lambda$ = {law.lam:.2f}"
        axes[0].plot(strain, a / R, style, color="black", label=label)
        axes[1].plot(strain, H, style, color="black", label=label)
        axes[2].plot(strain, P / (sigma_y * np.pi * R**2), style, color="black", label=label)
    axes[0].set(xlabel=r"$\gamma/2R$", ylabel=r"$a/R$")
    axes[1].set(xlabel=r"$\gamma/2R$", ylabel=r"$\bar H$")
    axes[2].set(xlabel=r"$\gamma/2R$", ylabel=r"$P/\sigma_y\pi R^2$")
    if loading != "SC":
        axes[1].set_ylim(0.0, 10.0)
        axes[2].set_ylim(0.0, 10.0)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120, metadata={"Software": "compax", "Creation Time": None})
    plt.close(fig)
    name = {"SC": "simple", "DC": "die (primary contacts)", "HC": "hydrostatic"}[loading]
    figure = {"SC": "3.19", "DC": "3.20", "HC": "3.21"}[loading]
    return {
        "path": str(path),
        "title": f"Semi-mechanistic law, {name} compaction (Fig. {figure})",
        "caption": (
            f"Normalized contact radius, hardness and force of the semi-mechanistic law for "
            f"{name} compaction, for the smallest (dashed) and largest (solid) lambda of "
            f"Table 3.2."
        ),
    }


def contact_figures(outdir: Path) -> list[dict]:
    """Write the contact-law figures of the report as PNG files.

    Parameters
    ----------
    outdir : pathlib.Path
        Output folder (created if missing).

    Returns
    -------
    figures : list of dict
        ``{"path", "title", "caption"}`` per figure.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    figures = [_rubber_figure(outdir / "contact_rubber_simple_compression.png")]
    for loading in ("SC", "DC", "HC"):
        path = outdir / f"contact_semimechanistic_{loading}.png"
        figures.append(_semimechanistic_figure(path, loading))
    return figures
