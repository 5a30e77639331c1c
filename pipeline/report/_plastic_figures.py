"""Report figures of elasto-plastic die compaction (issue 25): loading-unloading curves of the
similarity solution and the semi-mechanistic law against Hertz, the Heckel plot and the
contact-state counts of one small packing."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import xarray as xr  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from contact import ContactError  # noqa: E402
from contact.packing import ContactLaw, die_compaction, random_packing  # noqa: E402
from pipeline import InputError  # noqa: E402
from pipeline.config import check_options  # noqa: E402
from pipeline.io import write_csv_atomic, write_netcdf_atomic  # noqa: E402

__all__ = ["PLASTIC_MATERIAL", "plastic_figures", "plastic_summary", "run_compactions"]

#: MCC-like spheres, in the range of Table 3.1: E (MPa), nu, sigma_y (MPa).
PLASTIC_MATERIAL = {"E": 10.0e3, "nu": 0.3, "sigma_y": 50.0}
_LAWS = (
    ("hertz", "Hertz (elastic)", "black"),
    ("similarity", "similarity solution", "tab:orange"),
    ("semimechanistic", "semi-mechanistic, DC", "tab:blue"),
)


def _law(kind: str) -> ContactLaw:
    if kind == "hertz":
        return ContactLaw("hertz")
    return ContactLaw(kind, sigma_y=PLASTIC_MATERIAL["sigma_y"], loading="DC")


def run_compactions(settings: dict[str, Any], progress: bool = True) -> dict[str, xr.Dataset]:
    """One die compaction per law of the same packing, loading then unloading.

    ``settings`` is the ``packing.plastic`` block (``particles``, ``seed``,
    ``target_density``, ``loading_steps``, ``unloading_steps``), checked against its
    schema. Each dataset of :func:`contact.packing.die_compaction` gets the attributes
    ``E_MPa``, ``nu`` (the spheres) and ``wall_time_s`` (of its run).

    Raises
    ------
    InputError
        A setting out of its schema's range, or a target density at or below the
        packing's initial one.
    """
    from tqdm.auto import tqdm

    check_options(settings, "packing", "plastic")
    material = {k: PLASTIC_MATERIAL[k] for k in ("E", "nu")}
    packing = random_packing(settings["particles"], seed=settings["seed"], **material)
    out = {}
    bar = tqdm(_LAWS, desc="die compaction", unit="law", disable=not progress)
    for kind, _, _ in bar:
        bar.set_postfix_str(kind)
        start = time.perf_counter()
        try:
            ds = die_compaction(
                packing,
                _law(kind),
                target_density=settings["target_density"],
                loading_steps=settings["loading_steps"],
                unloading_steps=settings["unloading_steps"],
            )
        except ContactError as error:
            raise InputError(f"packing.plastic: {error}") from None
        ds.attrs.update(E_MPa=material["E"], nu=material["nu"])
        ds.attrs["wall_time_s"] = time.perf_counter() - start
        out[kind] = ds
    return out


def plastic_summary(datasets: dict[str, xr.Dataset]) -> pd.DataFrame:
    """The numbers the report quotes, one row per law, from the attributes of each dataset.

    Columns: ``law``, ``max_density``, ``max_punch_pressure_MPa``, ``unloaded_density``,
    ``springback`` (axial recovery :math:`(H_0 - H_\\mathrm{min})/H_\\mathrm{min}`),
    ``residual_wall_pressure_MPa``, ``heckel_yield_pressure_MPa``, ``heckel_r2``,
    ``energy_balance_error``, ``final_pressure_fraction`` and ``wall_time_s``; a number
    the law does not give (Hertz unloads elastically to its start) is ``nan``.
    """
    rows = []
    for kind, ds in datasets.items():
        row: dict[str, Any] = {"law": kind}
        loading = ds.phase.values == "loading"
        row["max_density"] = ds.attrs.get("max_density", float(ds.relative_density.max()))
        row["max_punch_pressure_MPa"] = ds.attrs.get(
            "max_punch_pressure_MPa", float(ds.punch_pressure_MPa[loading].max())
        )
        for name in (
            "unloaded_density",
            "springback",
            "residual_wall_pressure_MPa",
            "heckel_yield_pressure_MPa",
            "heckel_r2",
            "energy_balance_error",
            "final_pressure_fraction",
        ):
            row[name] = float(ds.attrs.get(name, np.nan))
        row["wall_time_s"] = float(ds.attrs["wall_time_s"])
        rows.append(row)
    return pd.DataFrame(rows)


def _pressure_figure(datasets: dict[str, xr.Dataset], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8.4, 4.2))
    for kind, label, colour in _LAWS:
        ds = datasets[kind]
        phase = ds.phase.values
        rho = ds.relative_density.values
        for name, marker, alpha, suffix in (
            ("punch_pressure_MPa", "o", 1.0, "punch"),
            ("wall_pressure_MPa", "s", 0.45, "die wall"),
        ):
            p = ds[name].values
            for part, style in (("loading", "-"), ("unloading", "--")):
                # each branch starts from the last point of the one before, so the curve is joined
                sel = np.flatnonzero(phase == part)
                sel = np.r_[sel[0] - 1, sel] if sel.size and sel[0] > 0 else sel
                keep = sel[p[sel] > 0]
                name_of = f"{label}, {suffix}" if part == "loading" else None
                ax.plot(rho[keep], p[keep], marker=marker, ms=3.5, ls=style, color=colour,
                        alpha=alpha, label=name_of)  # fmt: skip
        if "unloaded_density" in ds.attrs:
            # springback: an arrow from the densest state to where the punch leaves the compact
            top, end = ds.attrs["max_density"], ds.attrs["unloaded_density"]
            height = 0.05 if kind == "similarity" else 0.12
            ax.annotate(
                "",
                xy=(end, height),
                xytext=(top, height),
                xycoords=("data", "axes fraction"),
                textcoords=("data", "axes fraction"),
                arrowprops={"arrowstyle": "->", "color": colour},
            )
            ax.axvline(end, color=colour, ls=":", lw=1.0)
            ax.text(end, height, f"springback {100 * ds.attrs['springback']:.1f} % ",
                    color=colour, transform=ax.get_xaxis_transform(), va="center",
                    ha="right", fontsize=7)  # fmt: skip
    ax.set_yscale("log")
    ax.set(xlabel="relative density ρ", ylabel="pressure (MPa)")
    ax.legend(frameon=False, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _heckel_figure(datasets: dict[str, xr.Dataset], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(5.4, 3.8))
    for kind, label, colour in _LAWS[1:]:
        ds = datasets[kind]
        loading = ds.phase.values == "loading"
        p = ds.punch_pressure_MPa.values[loading]
        y = ds.heckel.values[loading]
        if "heckel_yield_pressure_MPa" in ds.attrs:
            P_y, r2 = ds.attrs["heckel_yield_pressure_MPa"], ds.attrs["heckel_r2"]
            name = f"{label}: $P_y$ = {P_y:.3g} MPa ($r^2$ = {r2:.2f})"
        else:
            name = f"{label}: no fit (fewer than 3 steps in the window)"
        ax.plot(p, y, "o", ms=4, color=colour, label=name)
        if "heckel_yield_pressure_MPa" in ds.attrs:
            w0, w1 = np.asarray(ds.attrs["heckel_window"], dtype=float)
            top = np.nanmax(p)
            line = np.linspace(w0 * top, w1 * top, 2)
            ax.plot(line, line / P_y + ds.attrs["heckel_intercept"], "-", color=colour)
    ax.set(xlabel="punch pressure p (MPa)", ylabel="ln 1/(1 − ρ)")
    ax.legend(frameon=False, fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _states_figure(ds: xr.Dataset, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8.4, 3.6))
    step = ds.step.values
    for name, label, colour in (
        ("plastic_contacts", "plastic (on the loading law past yield)", "tab:red"),
        ("elastic_contacts", "elastic (on the loading law before yield)", "tab:green"),
        ("unloading_contacts", "unloading (elastic branch below the maximum)", "tab:blue"),
    ):
        ax.plot(step, ds[name].values, "o-", ms=3.5, color=colour, label=label)
    unloading = np.flatnonzero(ds.phase.values == "unloading")
    if unloading.size:
        ax.axvspan(unloading[0] - 0.5, step[-1] + 0.5, color="0.92", zorder=0)
        ax.text(unloading[0] - 0.4, 1.01, "unloading", transform=ax.get_xaxis_transform(),
                va="bottom", fontsize=8, color="0.4")  # fmt: skip
    ax.set(xlabel="load step", ylabel="loaded contacts")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(frameon=False, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plastic_figures(
    outdir: Path, settings: dict[str, Any], record: dict[str, Any], progress: bool = True
) -> dict[str, Any]:
    """Run the compactions of :func:`run_compactions` and write their figures and data.

    Writes into ``outdir``: ``plastic_pressure.png`` (punch and die-wall pressure against
    relative density, loading and unloading, springback marked), ``plastic_heckel.png``
    (the Heckel plot of the plastic laws with the fitted line over its window),
    ``plastic_states.png`` (contact-state counts per step of the semi-mechanistic law),
    ``compaction_<law>.nc`` (each dataset) and ``summary.csv`` (:func:`plastic_summary`),
    the data files with the provenance ``record``.

    Returns
    -------
    dict
        ``figures``: ``{"path", "title", "caption"}`` per figure; ``summary``: the table.
    """
    outdir = Path(outdir)
    datasets = run_compactions(settings, progress)
    for kind, ds in datasets.items():
        write_netcdf_atomic(outdir / f"compaction_{kind}.nc", ds, record)
    summary = plastic_summary(datasets)
    write_csv_atomic(outdir / "summary.csv", summary, record)
    _pressure_figure(datasets, outdir / "plastic_pressure.png")
    _heckel_figure(datasets, outdir / "plastic_heckel.png")
    _states_figure(datasets["semimechanistic"], outdir / "plastic_states.png")
    semi = datasets["semimechanistic"]
    spheres = (
        f"{semi.attrs['particles']} polydisperse spheres (106-355 µm, "
        f"E = {PLASTIC_MATERIAL['E'] / 1e3:g} GPa, ν = {PLASTIC_MATERIAL['nu']:g}, "
        f"σy = {PLASTIC_MATERIAL['sigma_y']:g} MPa, MCC-like, Table 3.1) in a frictionless die, "
        f"compacted to ρ = {settings['target_density']:g} in {settings['loading_steps']} steps"
    )
    figures = [
        {
            "path": str(outdir / "plastic_pressure.png"),
            "title": "Elasto-plastic die compaction: loading and unloading against Hertz",
            "caption": f"{spheres}, then unloaded. Punch (circles) and die-wall (faint squares) "
            "pressure against relative density, loading solid and unloading dashed, log scale: "
            "the plastic laws (similarity solution orange, semi-mechanistic DC law blue) need a "
            "fraction of the Hertz pressure (black) for the same density, and on unloading they "
            "keep most of it: the dotted line and percentage mark where the punch leaves each "
            "compact and its springback (H₀ − H_min)/H_min.  Hertz unloads elastically to the "
            "start of the punch (the frictionless packing may rearrange, so that its unloading "
            "need not retrace the loading).  The die-wall pressure that stays at the end is "
            "the residual wall pressure of the table.",
        },
        {
            "path": str(outdir / "plastic_heckel.png"),
            "title": "Heckel plot of the plastic laws",
            "caption": "ln 1/(1 − ρ) against punch pressure over the loading steps (points) "
            "and the least-squares Heckel line (Heckel 1961) over its window, 30-90 % of the "
            "largest punch pressure; the legend gives the mean yield pressure P_y = 1/slope "
            "and r² of each fit.  Below the window rearrangement densifies faster than the "
            "line.",
        },
        {
            "path": str(outdir / "plastic_states.png"),
            "title": "Contact states of the semi-mechanistic law per load step",
            "caption": "Loaded contacts on their plastic loading law (past first yield), in "
            "their elastic regime before yield, and on their elastic unloading branch below "
            "their historical maximum, per recorded step of the semi-mechanistic DC run; the "
            "grey band is the unloading.  During loading most contacts are plastic, and a "
            "growing number unload as the packing rearranges; on unloading nearly every loaded "
            "contact is on its elastic branch (a few reload past their maximum as the packing "
            "rearranges), and contacts open as the punch rises.  Those still loaded at the end "
            "hold the compact against the die wall: its residual stress.",
        },
    ]
    return {"figures": figures, "summary": summary}
