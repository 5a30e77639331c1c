"""Build the self-contained HTML comparison report ``results/report/index.html``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import jinja2
import pandas as pd

from pipeline import __version__
from pipeline.config import WorkflowConfig
from pipeline.io import atomic_directory, provenance, sha256, write_text_atomic
from pipeline.io._files import read_csv, read_json, read_netcdf, reading
from pipeline.report import _figures as figures
from pipeline.report._calibration import calibration_context
from pipeline.report._ct import ct_context
from pipeline.report._fe import fe_context

TEMPLATES = Path(__file__).resolve().parent / "templates"


def _read_csv(path: Path) -> pd.DataFrame:
    return read_csv(path, "a results table (run the workflow's earlier stages first)")


def _curve(path: Path) -> pd.DataFrame:
    dataset = read_netcdf(path, "a reduced test curve")
    with reading(path, "a reduced test curve"):
        return dataset[["strain_1", "stress_MPa"]].to_dataframe()


def _html_table(frame: pd.DataFrame, float_format: str = "{:.4g}") -> str:
    return frame.to_html(
        index=False,
        na_rep="–",
        classes="table",
        border=0,
        float_format=lambda v: float_format.format(v),
    )


def build_report(cfg: WorkflowConfig, results: str | Path, out_dir: str | Path) -> Path:
    """Write the report folder ``out_dir`` (index.html + figures/) from workflow results.

    The folder is built beside its destination and moved into place at the end, so an
    interrupted build never leaves a half-written report.
    """
    results, out_dir = Path(results), Path(out_dir)
    tests_dir = results / "tests"
    with atomic_directory(out_dir) as tmp:
        (tmp / "figures").mkdir()
        context = _context(cfg, tests_dir, tmp / "figures")
        context["contact_figures"] = _figure_folder(results / "contact", tmp / "figures")
        context["packing_figures"] = _figure_folder(results / "packing", tmp / "figures")
        context["plastic"] = _plastic_section(results / "packing_plastic", tmp / "figures")
        context["calibration"] = calibration_context(results, tmp / "figures")
        context["ct"] = ct_context(cfg, results, tmp / "figures")
        context["fe"] = fe_context(results, tmp / "figures")
        template = jinja2.Environment(
            loader=jinja2.FileSystemLoader(TEMPLATES), autoescape=True
        ).get_template("index.html")
        write_text_atomic(tmp / "index.html", template.render(**context))
    return out_dir / "index.html"


def _context(cfg: WorkflowConfig, tests_dir: Path, fig_dir: Path) -> dict[str, Any]:
    summary = _read_csv(tests_dir / "summary.csv")
    levels = _read_csv(tests_dir / "strain_levels.csv")
    ageing = _read_csv(tests_dir / "ageing.csv")
    tests = cfg.tests
    state_of = tests["state"].to_dict()
    formulation_of = tests["specimen_id"].map(cfg.specimens["formulation"]).to_dict()
    curves = {t: _curve(tests_dir / t / "curve.nc") for t in tests.index}
    cyclic_ids = tests.index[tests["kind"] == "cyclic"].tolist()
    cycles = {t: _read_csv(tests_dir / t / "cycles.csv") for t in cyclic_ids}

    rows = summary.set_index("test_id")
    sections = []
    for formulation in sorted(set(formulation_of.values())):
        ids = [t for t in tests.index if formulation_of[t] == formulation]
        figs = []
        by_specimen: dict[str, list[str]] = {}
        for t in ids:
            if t in cycles:
                by_specimen.setdefault(tests.loc[t, "specimen_id"], []).append(t)
        for specimen_id, group in by_specimen.items():
            figs.append(
                _figure(
                    figures.cyclic_curves(
                        {t: curves[t] for t in group},
                        state_of,
                        specimen_id,
                        fig_dir / f"cyclic_{specimen_id}.png",
                    ),
                    f"Cyclic nominal stress–strain response of {specimen_id}, virgin and after "
                    "ageing (as thesis Fig. 4.12).",
                )
            )
            figs.append(
                _figure(
                    figures.cycle_metrics(
                        {t: cycles[t] for t in group},
                        state_of,
                        specimen_id,
                        fig_dir / f"cycles_{specimen_id}.png",
                    ),
                    f"Peak and valley stress, cumulative dissipated energy and apparent "
                    f"stiffness per cycle of {specimen_id}; circles virgin, squares aged "
                    "(Figs 4.13–4.14).",
                )
            )
        mono = [t for t in ids if tests.loc[t, "kind"] == "monotonic"]
        unload = [t for t in ids if tests.loc[t, "kind"] == "loading_unloading"]
        level_row = levels[levels["formulation"] == formulation].iloc[0].to_dict()
        recommended = {
            key: level_row.get(f"recommended_{key}")
            for key in ("strain_max", "strain_min_upper_bound", "strain_min")
        }
        if mono or unload:
            figs.append(
                _figure(
                    figures.monotonic_curves(
                        {t: curves[t] for t in mono},
                        {
                            t: (
                                _get(rows, t, "ultimate_stress_MPa"),
                                _get(rows, t, "ultimate_strain_1"),
                            )
                            for t in mono
                        },
                        {t: curves[t] for t in unload},
                        {t: _get(rows, t, "residual_strain_1") for t in unload},
                        recommended,
                        formulation,
                        fig_dir / f"monotonic_{formulation}.png",
                    ),
                    "Monotonic compression with ultimate strength, and loading–unloading "
                    "with residual strain; vertical lines: recommended cyclic strain levels "
                    "(Ch. 4.3; Figs 4.6, 4.8–4.9).",
                )
            )
        sections.append({"formulation": formulation, "figures": figs})

    virgin_cycles = {t: cycles[t] for t in cyclic_ids if state_of[t] == "virgin"}
    comparison_figure = _figure(
        figures.formulation_comparison(
            virgin_cycles, formulation_of, fig_dir / "formulations.png"
        ),
        "Virgin cyclic tests of all formulations: apparent stiffness, peak stress relative "
        "to the first cycle and fractional peak change per cycle (Fig. 6.4).",
    )
    return {
        "version": __version__,
        "specimens": _html_table(cfg.specimens.reset_index(drop=True), "{:.6g}"),
        "tests": _html_table(_test_table(summary)),
        "comparison": _html_table(_comparison_table(summary, levels)),
        "levels": _html_table(_levels_table(levels)),
        "ageing": _html_table(_ageing_table(ageing)) if len(ageing) else None,
        "sections": sections,
        "comparison_figure": comparison_figure,
        "provenance": _provenance(cfg, tests),
    }


def _figure_folder(folder: Path, fig_dir: Path) -> list[dict]:
    """Copy a figure folder's PNGs (listed in its figures.json) into the report."""
    index = folder / "figures.json"
    if not index.exists():
        return []
    figures = read_json(index, "a figure index")
    with reading(index, "a figure index"):
        figures = figures["figures"]
    for figure in figures:
        shutil.copy(folder / figure["path"], fig_dir / figure["path"])
        figure["src"] = f"figures/{figure['path']}"
    return figures


def _plastic_section(folder: Path, fig_dir: Path) -> dict | None:
    """Figures and summary table of the elasto-plastic die compaction (issue 25)."""
    figures = _figure_folder(folder, fig_dir)
    if not figures:
        return None
    summary = read_csv(folder / "summary.csv", "the die-compaction summary")
    names = {
        "law": "law",
        "max_density": "max ρ",
        "max_punch_pressure_MPa": "max punch (MPa)",
        "unloaded_density": "unloaded ρ",
        "springback": "springback",
        "residual_wall_pressure_MPa": "residual die wall (MPa)",
        "heckel_yield_pressure_MPa": "Heckel P_y (MPa)",
        "heckel_r2": "Heckel r²",
        "energy_balance_error": "energy balance error",
        "final_pressure_fraction": "last/max punch pressure",
        "wall_time_s": "wall time (s)",
    }
    with reading(folder / "summary.csv", "the die-compaction summary"):
        table = summary[list(names)].rename(columns=names)
    return {"figures": figures, "summary": _html_table(table, "{:.3g}")}


def _get(rows: pd.DataFrame, test_id: str, column: str) -> float | None:
    if column not in rows.columns:
        return None
    value = rows.loc[test_id, column]
    return None if pd.isna(value) else float(value)


def _figure(path: Path, caption: str) -> dict:
    return {"src": f"figures/{path.name}", "caption": caption}


def _test_table(summary: pd.DataFrame) -> pd.DataFrame:
    columns = {
        "test_id": "test",
        "specimen_id": "specimen",
        "state": "state",
        "kind": "kind",
        "n_samples": "samples",
        "toe_offset_1": "toe offset ε_o",
        "ultimate_stress_MPa": "ultimate (MPa)",
        "ultimate_strain_1": "ε at ultimate",
        "residual_strain_1": "residual ε",
        "first_peak_stress_MPa": "1st peak (MPa)",
        "last_peak_stress_MPa": "last peak (MPa)",
        "cumulative_energy_MJ_m3": "cum. energy (MJ/m³)",
        "stabilization_cycle": "stabilized at cycle",
    }
    present = [c for c in columns if c in summary.columns]
    return summary[present].rename(columns=columns)


def _comparison_table(summary: pd.DataFrame, levels: pd.DataFrame) -> pd.DataFrame:
    """One row per formulation: the quantities Ch. 4.3–4.4 and 6.2 compare.

    The cyclic columns describe the formulation's main virgin cyclic test: the one whose
    specimen was also tested after ageing (Ch. 4.4), else the first in the sheet.
    """
    rows = []
    aged_specimens = set(summary.loc[summary["state"] == "aged", "specimen_id"])
    for formulation, group in summary.groupby("formulation", sort=True):
        virgin_cyclic = group[(group["kind"] == "cyclic") & (group["state"] == "virgin")]
        main = virgin_cyclic[virgin_cyclic["specimen_id"].isin(aged_specimens)]
        main = main if len(main) else virgin_cyclic
        mono = group[group["kind"] == "monotonic"]
        row: dict[str, Any] = {"formulation": formulation}
        if "ultimate_stress_MPa" in mono:
            row["mean ultimate (MPa)"] = mono["ultimate_stress_MPa"].mean()
            row["mean ε at ultimate"] = mono["ultimate_strain_1"].mean()
            row["monotonic tests without ultimate"] = int(mono["ultimate_stress_MPa"].isna().sum())
        if len(main):
            test = main.iloc[0]
            row["cyclic test"] = test["test_id"]
            row["apparent stiffness (MPa)"] = (
                f"{test['min_apparent_stiffness_MPa']:.2f}–{test['max_apparent_stiffness_MPa']:.2f}"
            )
            row["1st peak (MPa)"] = test["first_peak_stress_MPa"]
            row["last/1st peak"] = test["last_to_first_peak_ratio"]
            row["cum. energy (MJ/m³)"] = test["cumulative_energy_MJ_m3"]
            row["stabilized at cycle"] = test["stabilization_cycle"]
        rows.append(row)
    return pd.DataFrame(rows)


def _levels_table(levels: pd.DataFrame) -> pd.DataFrame:
    names = {
        "formulation": "formulation",
        "basis": "ε_max from",
        "recommended_mean_ultimate_strain": "mean ε_ultimate",
        "recommended_strain_max": "ε_max,cyclic",
        "recommended_strain_min_upper_bound": "ε_min upper bound (2/3 ε_max)",
        "residual_strain_1": "residual ε (lower bound)",
        "recommended_feasible": "feasible",
        "recommended_strain_min": "suggested ε_min",
        "used_strain_max": "ε_max used",
        "used_strain_min": "ε_min used",
    }
    present = [c for c in names if c in levels.columns]
    return levels[present].rename(columns=names)


def _ageing_table(ageing: pd.DataFrame) -> pd.DataFrame:
    """The mean % change rows of the virgin-vs-aged comparison (as Ch. 4.4.2 quotes)."""
    mean = ageing[ageing["cycle"].astype(str) == "mean"].drop(columns=["cycle"])
    names = {
        "specimen_id": "specimen",
        "peak_stress_MPa_change_pct": "peak stress",
        "valley_stress_MPa_change_pct": "valley stress",
        "apparent_stiffness_MPa_change_pct": "apparent stiffness",
        "dissipated_energy_MJ_m3_change_pct": "dissipated energy per cycle",
        "cumulative_energy_MJ_m3_change_pct": "cumulative energy",
    }
    return mean.rename(columns=names)


def _provenance(cfg: WorkflowConfig, tests: pd.DataFrame) -> dict:
    files = [cfg.path, cfg.config["specimens"], cfg.config["tests"], cfg.config["scans"]]
    files.append(cfg.config["formulations"])
    record = provenance(files)
    raw = [{"file": p, "sha256": sha256(p)} for p in tests["path"]]
    return {
        "version": record["version"],
        "config": json.dumps(cfg.config, indent=2, sort_keys=True),
        "files": [{"file": k, "sha256": v} for k, v in record["inputs"].items()] + raw,
    }
