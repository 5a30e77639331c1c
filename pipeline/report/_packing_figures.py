"""Report figures of the packing solver: Figs 2.9-2.12 and die compaction of a small packing."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from contact.packing import ContactLaw, die_compaction, random_packing, single_particle  # noqa: E402

__all__ = ["packing_figures"]

RUBBER = {"E": 1.85, "nu": 0.48, "R": 10.0}
_VARIANTS = (
    ("Hertz", "hertz", 1, False, "black", "--"),
    ("nonlocal", "nonlocal", 1, False, "black", "-"),
    ("2-term", "nonlocal", 2, True, "tab:red", "-"),
    ("4-term", "nonlocal", 4, True, "tab:blue", "-"),
)
_FAMILY_STYLE = {"vertical": 1.0, "lateral_x": 0.6, "lateral_y": 0.4, "oblique": 0.25}
_FIGURES = {"simple": "2.9", "die": "2.10", "hydrostatic": "2.11", "die_oblique": "2.12"}


def _single_particle_figure(path: Path, configuration: str) -> dict:
    strain = np.linspace(0.0, 0.6, 61)
    gamma = 2.0 * RUBBER["R"] * strain
    fig, (ax_f, ax_a) = plt.subplots(1, 2, figsize=(9, 3.6))
    for label, law, terms, corrected, colour, style in _VARIANTS:
        ds = single_particle(
            configuration, law, gamma=gamma, terms=terms, radius_correction=corrected, **RUBBER
        )
        for family in ds.contact.values:
            alpha = _FAMILY_STYLE[str(family)]
            F = ds.force_N.sel(contact=family) / (np.pi * RUBBER["R"] ** 2)
            a = ds.radius_mm.sel(contact=family) / RUBBER["R"]
            name = label if family == "vertical" else None
            ax_f.plot(strain, F, color=colour, ls=style, alpha=alpha, label=name)
            ax_a.plot(strain, a, color=colour, ls=style, alpha=alpha)
    ax_f.set(xlabel="γ/2R", ylabel="F/πR² (MPa)")
    ax_a.set(xlabel="γ/2R", ylabel="a'/R")
    ax_f.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return {
        "path": str(path),
        "title": f"Single rubber sphere, {configuration.replace('_', ' ')} "
        f"(Fig. {_FIGURES[configuration]})",
        "caption": "Force F/πR² and contact radius a'/R against γ/2R for E = 1.85 MPa, ν = 0.48, "
        "R = 10 mm: Hertz (dashed), nonlocal (black), nonlocal with radius correction and two- "
        "(red) or four-term (blue) curvature correction.  Fainter curves are lateral and oblique "
        "contacts; the nonlocal curves end where the law has no equilibrium.",
    }


_COMPACTION_LAWS = (
    ("Hertz", ContactLaw("hertz"), "black", "--"),
    ("nonlocal", ContactLaw("nonlocal"), "black", "-"),
    ("nonlocal, 4-term + a'", ContactLaw("nonlocal", 4, True), "tab:blue", "-"),
)


def _compaction_figure(path: Path) -> dict:
    packing = random_packing(30, seed=3)
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for label, law, colour, style in _COMPACTION_LAWS:
        ds = die_compaction(packing, law, target_density=0.7, loading_steps=4, unloading_steps=0)
        ax.plot(
            ds.relative_density,
            ds.punch_pressure_MPa,
            "o",
            ls=style,
            color=colour,
            label=f"{label}, punch",
        )
        ax.plot(
            ds.relative_density,
            ds.wall_pressure_MPa,
            "s",
            ls=style,
            color=colour,
            alpha=0.4,
            label=f"{label}, die wall",
        )
    ax.set(xlabel="relative density", ylabel="pressure (MPa)")
    ax.legend(frameon=False, fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return {
        "path": str(path),
        "title": "Die compaction of a small random packing: Hertz, nonlocal, corrected",
        "caption": f"{len(packing.spheres)} polydisperse spheres (106-355 µm, E = 1 GPa, ν = 0.3) "
        "jammed in a cylindrical die and compacted by the top punch; punch (circles) and "
        "die-wall (faint squares) pressure against relative density for the Hertz law "
        "(dashed), the nonlocal law (black) and the nonlocal law with four curvature terms "
        "and radius correction (blue).",
    }


def packing_figures(outdir: Path) -> list[dict]:
    """Write the packing-solver figures as PNG files into ``outdir``.

    Returns
    -------
    list of dict
        ``{"path", "title", "caption"}`` per figure.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    figures = [_single_particle_figure(outdir / f"packing_single_{c}.png", c) for c in _FIGURES]
    figures.append(_compaction_figure(outdir / "packing_die_compaction.png"))
    return figures
