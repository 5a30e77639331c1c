"""Calibration section of the report: fit curves (Figs 5.3a, 6.1), per-cycle stiffness and
energy (Fig. 5.3b–c), validation unloading (Fig. 5.3d), sensitivity (Figs 5.4–5.6) and
Sobol indices, the parameter table laid out like Table 6.1, and the formulations side by
side."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline.io._files import read_csv, read_json  # noqa: E402

PERCENT = 100.0

#: Rows of the Table 6.1 layout: (group, symbol in results, label in the table).
_LABELS = {
    "mu_e": "μᵉ = Σ μₖαₖ/2 (MPa)",
    "mu_total": "μ = μᵉ + Σ μⱼⁱ (MPa)",
    "c_over_s": "c/s",
    "strain_offset": "ε_o",
    "beta_c": "β_c",
    "beta_s": "β_s",
}


def save_figure(fig: plt.Figure, path: Path) -> str:
    """Save a report figure (reproducible PNG metadata), close it, and return its name."""
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": "compax", "Creation Time": None})
    plt.close(fig)
    return path.name


def _read(path: Path) -> pd.DataFrame:
    return read_csv(path, "a calibration table")


def _read_optional(path: Path) -> pd.DataFrame:
    """A CSV that may hold no table (e.g. no cyclic test): an empty frame then."""
    try:
        return _read(path)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()


def _fit_figure(name: str, curves: pd.DataFrame, offset: float, path: Path) -> str:
    tests = list(dict.fromkeys(curves["test_id"]))
    fig, axes = plt.subplots(1, len(tests), figsize=(4.6 * len(tests), 3.6), squeeze=False)
    for ax, test_id in zip(axes[0], tests, strict=True):
        rows = curves[curves["test_id"] == test_id]
        ax.plot(PERCENT * rows["strain_1"], rows["stress_MPa"], ":", color="0.3", lw=1.0,
                label="experiment")  # fmt: skip
        ax.plot(PERCENT * rows["strain_1"], rows["model_stress_MPa"], "-", color="tab:red",
                lw=1.0, label="model")  # fmt: skip
        ax.axvline(PERCENT * offset, ls="--", color="tab:blue", lw=0.8, label="ε_o")
        ax.set_title(f"{name}: {test_id} ({rows['kind'].iloc[0]})")
        ax.set_xlabel("nominal strain (%)")
        ax.set_ylabel("nominal stress (MPa)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def _cycles_figure(name: str, cycles: pd.DataFrame, path: Path) -> str:
    fig, axes = plt.subplots(1, 2, figsize=(9.2, 3.5))
    for test_id, rows in cycles.groupby("test_id", sort=False):
        for ax, column in zip(axes, ("apparent_stiffness_MPa", "cumulative_energy_MJ_m3"),
                              strict=True):  # fmt: skip
            ax.plot(rows["cycle"], rows[column], "o", ms=3, label=f"{test_id} experiment")
            ax.plot(rows["cycle"], rows[f"{column}_model"], "-", label=f"{test_id} model")
    axes[0].set_ylabel("apparent stiffness (MPa)")
    axes[1].set_ylabel("cumulative dissipated energy (MJ/m³)")
    for ax, letter in zip(axes, "bc", strict=True):
        ax.set_xlabel("cycle")
        ax.set_title(f"{name} ({letter})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, path)


def _validation_figure(name: str, curves: pd.DataFrame, path: Path) -> str:
    fig, ax = plt.subplots(figsize=(4.8, 3.6))
    for test_id, rows in curves.groupby("test_id", sort=False):
        peak = int(np.argmax(rows["strain_1"].to_numpy()))
        tail = rows.iloc[peak:]
        ax.plot(PERCENT * tail["strain_1"], tail["stress_MPa"], ":", lw=1.2,
                label=f"{test_id} experiment")  # fmt: skip
        ax.plot(PERCENT * tail["strain_1"], tail["model_stress_MPa"], "-", lw=1.0,
                label=f"{test_id} model")  # fmt: skip
    ax.set_title(f"{name}: unloading (validation)")
    ax.set_xlabel("nominal strain (%)")
    ax.set_ylabel("nominal stress (MPa)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def _oat_figure(name: str, curves: pd.DataFrame, peaks: pd.DataFrame, path: Path) -> str:
    params = list(dict.fromkeys(curves["parameter"]))
    ncols = 4
    nrows = int(np.ceil(len(params) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.4 * ncols, 2.7 * nrows), squeeze=False)
    styles = {0: "-.", 1: "-", 2: "--"}
    for ax, param in zip(axes.flat, params, strict=False):
        factors = sorted(curves.loc[curves["parameter"] == param, "factor"].unique())
        scale_function = param in ("c", "s", "beta_c", "beta_s")
        for k, factor in enumerate(factors):
            label = f"× {factor:g}"
            if scale_function:  # Fig. 5.5: peak stress per cycle
                rows = peaks[(peaks["parameter"] == param) & (peaks["factor"] == factor)]
                ax.plot(rows["cycle"], rows["peak_stress_MPa"], styles[k], label=label)
                ax.set_xlabel("cycle")
            else:
                response = "loading_unloading" if param in ("m", "p") else "stable_cycle"
                rows = curves[(curves["parameter"] == param) & (curves["factor"] == factor)
                              & (curves["response"] == response)]  # fmt: skip
                ax.plot(PERCENT * rows["strain_1"], rows["stress_MPa"], styles[k], lw=0.9,
                        label=label)  # fmt: skip
                ax.set_xlabel("nominal strain (%)")
        ax.set_title(param, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(params) :]:
        ax.axis("off")
    fig.suptitle(f"{name}: one-at-a-time sensitivity (Figs 5.4–5.6)")
    return save_figure(fig, path)


def _sobol_figure(name: str, sobol: pd.DataFrame, path: Path) -> str:
    outputs = list(dict.fromkeys(sobol["output"]))
    fig, axes = plt.subplots(1, len(outputs), figsize=(3.6 * len(outputs), 3.4), squeeze=False)
    for ax, output in zip(axes[0], outputs, strict=True):
        rows = sobol[sobol["output"] == output]
        x = np.arange(len(rows))
        ax.bar(x - 0.2, rows["S1"].fillna(0), 0.4, yerr=rows["S1_conf"].fillna(0), label="S1")
        ax.bar(x + 0.2, rows["ST"].fillna(0), 0.4, yerr=rows["ST_conf"].fillna(0), label="ST")
        ax.set_xticks(x, rows["parameter"], rotation=90, fontsize=7)
        ax.set_title(output, fontsize=9)
        ax.set_ylim(0, 1.1)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
    fig.suptitle(f"{name}: Sobol indices")
    return save_figure(fig, path)


def _html(frame: pd.DataFrame) -> str:
    return frame.to_html(index=False, na_rep="–", classes="table", border=0,
                         float_format=lambda v: f"{v:.4g}")  # fmt: skip


def _value(value: float, error: float) -> str:
    if not np.isfinite(value):
        return "–"
    text = f"{value:.4g}"
    return f"{text} ± {error:.2g}" if np.isfinite(error) else text


def calibration_context(results_dir: Path, fig_dir: Path) -> dict | None:
    """Write the calibration figures into ``fig_dir``; return the partial's context.

    Reads ``results_dir/calibration/<formulation>/{fit,validation,sensitivity}/``; returns
    ``None`` when there is no calibration. The context has ``formulations`` (one dict per
    formulation: ``name``, ``rmse``, ``agreement``, ``n_evaluations``, ``strain_offset``,
    ``warnings``, ``figures`` as ``{"src", "caption"}``, ``per_test`` and ``validation``
    HTML tables) and ``parameter_table`` (HTML, Table 6.1 layout: one column per
    formulation, value ± standard error).
    """
    results_dir, fig_dir = Path(results_dir), Path(fig_dir)
    root = results_dir / "calibration"
    fits = sorted(root.glob("*/fit/result.json")) if root.is_dir() else []
    if not fits:
        return None
    formulations, tables = [], {}
    for result_path in fits:
        folder = result_path.parent.parent
        name = folder.name
        result = read_json(result_path, "a calibration result")
        fit = result_path.parent
        figures = []
        curves = _read(fit / "curves.csv")
        src = _fit_figure(
            name, curves, result["strain_offset"], fig_dir / f"calibration_fit_{name}.png"
        )
        figures.append({"src": f"figures/{src}", "caption": f"{name}: experimental data (dotted) "
                        "and calibrated model (solid); the dashed line marks the fitted "
                        "machine–specimen mismatch offset ε_o (as Figs 5.3a, 6.1)."})  # fmt: skip
        cycles = _read_optional(fit / "cycles.csv")
        if len(cycles):
            src = _cycles_figure(name, cycles, fig_dir / f"calibration_cycles_{name}.png")
            figures.append({"src": f"figures/{src}", "caption": f"{name}: measured and "
                            "model apparent stiffness (b) and cumulative dissipated energy "
                            "(c) per cycle (as Fig. 5.3b–c)."})  # fmt: skip
        validation_html = None
        validation_dir = folder / "validation"
        if (validation_dir / "validation.csv").is_file():
            table = _read(validation_dir / "validation.csv")
            validation_html = _html(table) if len(table) else None
            vcurves = _read(validation_dir / "curves.csv")
            if len(vcurves):
                src = _validation_figure(
                    name, vcurves, fig_dir / f"calibration_validation_{name}.png"
                )
                figures.append({"src": f"figures/{src}", "caption": f"{name}: unloading of "
                                "the virgin loading–unloading tests not used in the fit, "
                                "experiment and model prediction (as Fig. 5.3d)."})  # fmt: skip
        sensitivity = folder / "sensitivity"
        if (sensitivity / "sobol.csv").is_file():
            src = _oat_figure(name, _read(sensitivity / "oat_curves.csv"),
                              _read(sensitivity / "oat_peaks.csv"),
                              fig_dir / f"calibration_oat_{name}.png")  # fmt: skip
            figures.append({"src": f"figures/{src}", "caption": f"{name}: one parameter "
                            "decreased (dash-dotted) and increased (dashed) from the "
                            "calibrated value (solid): stable cycle for μⱼⁱ and γⱼ (Fig. 5.4), "
                            "peak stress per cycle for c, s, β_c, β_s (Fig. 5.5), "
                            "loading–unloading for m, p (Fig. 5.6)."})  # fmt: skip
            src = _sobol_figure(name, _read(sensitivity / "sobol.csv"),
                                fig_dir / f"calibration_sobol_{name}.png")  # fmt: skip
            figures.append({"src": f"figures/{src}", "caption": f"{name}: first-order (S1) "
                            "and total (ST) Sobol indices over ±range of the calibrated "
                            "values, with 95 % bootstrap intervals."})  # fmt: skip
        table = _read(fit / "parameters.csv")
        tables[name] = table
        starts = pd.DataFrame.from_records(result["starts"])
        in_basin = starts.loc[starts["stage"] == "start", "in_best_basin"]
        formulations.append(
            {
                "name": name,
                "rmse": result["rmse_MPa"],
                "strain_offset": result["strain_offset"],
                "agreement": float(in_basin.mean()) if len(in_basin) else float("nan"),
                "n_starts": int(len(in_basin)),
                "n_evaluations": result["n_evaluations"],
                "warnings": result["warnings"],
                "figures": figures,
                "per_test": _html(pd.DataFrame.from_records(result["per_test"])),
                "validation": validation_html,
            }
        )
    return {"formulations": formulations, "parameter_table": _parameter_table(tables)}


def _parameter_table(tables: dict[str, pd.DataFrame]) -> str:
    """One row per parameter (Table 6.1 order), one column per formulation."""
    order: list[tuple[str, str]] = []
    # the formulation with the most branches first, so its groups set the order
    for table in sorted(tables.values(), key=len, reverse=True):
        for group, symbol in zip(table["group"], table["symbol"], strict=True):
            if (group, symbol) not in order:
                order.append((group, symbol))
    rank = {g: i for i, g in enumerate(dict.fromkeys(g for g, _ in order))}
    position = {item: i for i, item in enumerate(order)}
    order.sort(key=lambda item: (rank[item[0]], position[item]))
    rows = []
    for group, symbol in order:
        row = {"group": group, "parameter": _LABELS.get(symbol, symbol)}
        for name, table in tables.items():
            match = table[(table["group"] == group) & (table["symbol"] == symbol)]
            row[name] = (
                _value(float(match["value"].iloc[0]), float(match["stderr"].iloc[0]))
                if len(match) else "–"
            )  # fmt: skip
        rows.append(row)
    return _html(pd.DataFrame(rows))
