"""The mechanical-test stage: raw export → nominal curve → metrics, written with provenance.

This module does the file work around the pure reductions of
:mod:`pipeline.mechanical.cyclic`:
it reads a test named in the test sheet, converts it to nominal strain and stress with the
specimen sheet, detects the machine–specimen mating toe, reduces the test according to its
kind and writes ``curve.nc``, ``summary.json`` and (cyclic tests) ``cycles.csv``.
:func:`summarize_tests` then gathers every test into the cross-test tables of the report:
the per-test summary, the strain-level recommendation of Ch. 4.3 per formulation and the
virgin-vs-aged comparison of Ch. 4.4.2.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

import pipeline.mechanical.cyclic as cyclic
from pipeline._errors import InputError
from pipeline.config import WorkflowConfig
from pipeline.io import provenance, write_csv_atomic, write_json_atomic, write_netcdf_atomic
from pipeline.io._files import read_csv, read_json
from pipeline.io.mechanical import RawTest, read_test_file, to_nominal


def _value(value: Any) -> Any:
    """A sheet cell as a plain Python value; blank cells become ``None``."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    return value.item() if hasattr(value, "item") else value


def reduction_settings(cfg: WorkflowConfig) -> dict:
    """The ``tests_reduction`` section (its defaults filled in from the schema)."""
    return dict(cfg.config["tests_reduction"])


def test_record(cfg: WorkflowConfig, test_id: str) -> dict:
    """Test sheet row joined with its specimen: the resolved inputs of one test."""
    row = {k: _value(v) for k, v in cfg.test(test_id).items()}
    specimen = {k: _value(v) for k, v in cfg.specimen(row["specimen_id"]).items()}
    row["formulation"] = specimen["formulation"]
    row["height_mm"] = row.get("height_mm") or specimen["height_mm"]
    row["diameter_mm"] = specimen["diameter_mm"]
    return row


#: Fewest samples a test may have: the first loading path alone needs ten (monotonic).
MIN_SAMPLES = 10

#: Share of the force samples (of magnitude above 1 % of the largest) that are tensile
#: beyond which a compression test is taken to be read with the wrong sign.
_TENSILE_SHARE = 0.5


def reader_options(record: dict) -> dict:
    """`read_test_file` options of a test sheet row: format, sign, decimal, columns, units."""
    quantities = ("time", "displacement", "force")
    return {
        "format": record.get("format") or "auto",
        "sign": record.get("sign"),
        "decimal": record.get("decimal"),
        "columns": {q: record[f"{q}_column"] for q in quantities if record.get(f"{q}_column")},
        "units": {q: record[f"{q}_unit"] for q in quantities if record.get(f"{q}_unit")},
    }


def compression_sign(raw: RawTest, sign: str | None, test_id: str) -> tuple[RawTest, str | None]:
    """Check that a compression test reads as compression; correct a one-signed record.

    Every kind of test in the sheet is a compression test. When the sheet gives no
    ``sign`` and the whole record is tensile (machine methods that write compression
    positive), it is negated and a one-line notice says so; a record that is mostly
    tensile otherwise, or with a declared ``sign``, is refused.

    Returns
    -------
    (RawTest, str or None)
        The test in compax convention and the notice, if it was corrected.
    """
    force = raw.force_N
    scale = float(np.max(np.abs(force)))
    significant = force[np.abs(force) > 0.01 * scale] if scale > 0 else force[:0]
    tensile = np.count_nonzero(significant < 0)
    if not significant.size or tensile <= _TENSILE_SHARE * significant.size:
        return raw, None
    if sign is None and tensile == significant.size:
        notice = (
            f"{raw.path}: test '{test_id}': the load is all tensile in the {raw.format} "
            "sign convention; read as compression (set sign: compression_positive in the "
            "test sheet to say so)"
        )
        flipped = dataclasses.replace(raw, displacement_mm=-raw.displacement_mm, force_N=-force)
        return flipped, notice
    said = f"with sign = {sign}" if sign else f"in the {raw.format} sign convention"
    raise InputError(
        f"test '{test_id}': the load is tensile ({tensile / significant.size:.0%} of the "
        f"samples {said}); expected compression (or set sign in the test sheet: "
        "tension_positive or compression_positive)",
        raw.path,
    )


@contextmanager
def _about(path: Path, test_id: str) -> Iterator[None]:
    """Name the raw file and the test in an InputError of the reductions (which know
    neither)."""
    try:
        yield
    except InputError as error:
        if error.path is not None:
            raise
        raise InputError(f"test '{test_id}': {error.problem}", path) from None


def reduce_test(cfg: WorkflowConfig, test_id: str, out_dir: str | Path) -> dict:
    """Reduce one test of the sheet and write its outputs to ``out_dir``.

    Returns the summary (also written as ``summary.json``; ``notices`` lists corrections
    made on reading, such as a sign). Raises :class:`InputError` naming the raw file and
    the test for unreadable input, a tensile load, too few samples or fewer cycles than
    declared.
    """
    out_dir = Path(out_dir)
    record = test_record(cfg, test_id)
    settings = reduction_settings(cfg)
    path = Path(record["path"])
    raw = read_test_file(path, **reader_options(record))
    raw, notice = compression_sign(raw, record.get("sign"), test_id)
    if raw.time_s.size < MIN_SAMPLES:
        raise InputError(
            f"test '{test_id}': {raw.time_s.size} samples; the reduction of a test needs at "
            f"least {MIN_SAMPLES}",
            path,
        )
    with _about(path, test_id):
        summary, cycles, curve, toe = _reduce(raw, record, settings, test_id)
    if notice:
        summary["notices"] = [notice]

    record_prov = provenance(
        [path], {"test": record, "tests_reduction": settings, "config": str(cfg.path)}
    )
    dataset = _curve_dataset(curve, toe, test_id)
    write_netcdf_atomic(out_dir / "curve.nc", dataset, record_prov)
    if cycles is not None:
        write_csv_atomic(out_dir / "cycles.csv", cycles, record_prov)
    write_json_atomic(out_dir / "summary.json", {**summary, "provenance": record_prov})
    return summary


def _reduce(
    raw: RawTest, record: dict, settings: dict, test_id: str
) -> tuple[dict, pd.DataFrame | None, pd.DataFrame, float]:
    """Summary, per-cycle table (cyclic tests), nominal curve and toe offset of a test."""
    curve = to_nominal(raw, record["height_mm"], record["diameter_mm"])
    strain = curve["strain_1"].to_numpy()
    stress = curve["stress_MPa"].to_numpy()

    toe = cyclic.detect_toe(strain, stress) if settings["toe_compensation"] else 0.0
    summary: dict[str, Any] = {
        "test_id": test_id,
        "specimen_id": record["specimen_id"],
        "formulation": record["formulation"],
        "state": record["state"],
        "kind": record["kind"],
        "height_mm": record["height_mm"],
        "diameter_mm": record["diameter_mm"],
        "n_samples": int(strain.size),
        "max_strain_1": float(strain.max()),
        "max_stress_MPa": float(stress.max()),
        "toe_offset_1": float(toe),
    }
    cycles = None
    if record["kind"] == "cyclic":
        cycles = cyclic.reduce_cycles(strain, stress, record["strain_max"], record["strain_min"])
        declared = int(record["n_cycles"])
        if len(cycles) < declared:
            raise InputError(
                f"found {len(cycles)} complete cycles between strains "
                f"{record['strain_min']:g} and {record['strain_max']:g}, "
                f"but the test sheet declares n_cycles = {declared}"
            )
        summary.update(_cyclic_summary(cycles, settings["stabilization_tolerance"]))
    elif record["kind"] == "monotonic":
        ultimate, at_strain = cyclic.ultimate_strength(strain, stress)
        summary["ultimate_stress_MPa"] = _finite(ultimate)
        summary["ultimate_strain_1"] = _finite(at_strain)
    else:
        residual = cyclic.residual_strain(strain, stress)
        summary["residual_strain_1"] = _finite(residual)
        summary["residual_strain_compensated_1"] = _finite(residual - toe)
    return summary, cycles, curve, toe


def _finite(value: float | None) -> float | None:
    return None if value is None or not np.isfinite(value) else float(value)


def _cyclic_summary(cycles: pd.DataFrame, tolerance: float) -> dict:
    peaks = cycles["peak_stress_MPa"].to_numpy()
    stabilized = cyclic.stabilization_cycle(peaks, tolerance=tolerance)
    stiffness = cycles["apparent_stiffness_MPa"]
    return {
        "n_cycles_found": int(len(cycles)),
        "first_peak_stress_MPa": float(peaks[0]),
        "last_peak_stress_MPa": float(peaks[-1]),
        "last_to_first_peak_ratio": float(peaks[-1] / peaks[0]),
        "first_valley_stress_MPa": float(cycles["valley_stress_MPa"].iloc[0]),
        "last_valley_stress_MPa": float(cycles["valley_stress_MPa"].iloc[-1]),
        "min_apparent_stiffness_MPa": float(stiffness.min()),
        "max_apparent_stiffness_MPa": float(stiffness.max()),
        "first_cycle_energy_MJ_m3": float(cycles["dissipated_energy_MJ_m3"].iloc[0]),
        "cumulative_energy_MJ_m3": float(cycles["cumulative_energy_MJ_m3"].iloc[-1]),
        "stabilization_cycle": None if stabilized is None else int(stabilized),
    }


def _curve_dataset(curve: pd.DataFrame, toe: float, test_id: str) -> xr.Dataset:
    """The processed curve as a labelled Dataset (CF-style units and long names)."""
    variables = {
        "time_s": ("s", "time since the start of the test"),
        "displacement_mm": ("mm", "crosshead displacement, compression positive"),
        "force_N": ("N", "force, compression positive"),
        "strain_1": ("1", "nominal strain (h0 - h)/h0, compression positive"),
        "stress_MPa": ("MPa", "nominal stress F/A0, compression positive"),
    }
    data = {
        name: ("sample", curve[name].to_numpy(), {"units": units, "long_name": long})
        for name, (units, long) in variables.items()
    }
    data["strain_compensated_1"] = (
        "sample",
        curve["strain_1"].to_numpy() - toe,
        {"units": "1", "long_name": "nominal strain with the mating toe offset removed"},
    )
    dataset = xr.Dataset(data, coords={"sample": np.arange(len(curve))})
    dataset["sample"].attrs.update(units="1", long_name="sample index")
    dataset.attrs.update(test_id=test_id, toe_offset=float(toe), Conventions="CF-1.8")
    return dataset


def summarize_tests(cfg: WorkflowConfig, results_dir: str | Path) -> dict[str, pd.DataFrame]:
    """Gather the per-test outputs into the summary, strain-level and ageing tables.

    Writes ``summary.csv``, ``strain_levels.csv`` and ``ageing.csv`` into ``results_dir``
    (the folder holding one sub-folder per test) and returns the three tables.
    """
    results_dir = Path(results_dir)
    settings = reduction_settings(cfg)
    summaries = []
    inputs = []
    for test_id in cfg.tests.index:
        path = results_dir / test_id / "summary.json"
        inputs.append(path)
        data = read_json(path, "a test summary (run reduce-test first)")
        data.pop("provenance", None)
        data.pop("notices", None)
        summaries.append(data)
    table = pd.DataFrame(summaries)
    levels = _strain_levels(cfg, table, settings)
    ageing = _ageing(cfg, results_dir)
    inputs += [results_dir / t / "cycles.csv" for t in cfg.tests.index[cfg.tests.kind == "cyclic"]]
    record = provenance(inputs, {"tests_reduction": settings, "config": str(cfg.path)})
    write_csv_atomic(results_dir / "summary.csv", table, record)
    write_csv_atomic(results_dir / "strain_levels.csv", levels, record)
    write_csv_atomic(results_dir / "ageing.csv", ageing, record)
    return {"summary": table, "strain_levels": levels, "ageing": ageing}


def _strain_levels(cfg: WorkflowConfig, table: pd.DataFrame, settings: dict) -> pd.DataFrame:
    """Ch. 4.3's rule per formulation from its virgin monotonic and unloading tests.

    With an ultimate strength the maximum level is the 80 % rule and the unloading tests
    from that level give the lower bound of the minimum level. Without one (85-30 within
    30 %), each unloading test is a candidate maximum level with its own residual strain,
    as the thesis did with 85-30-03/04/05 (Fig. 4.9).
    """
    rows = []
    virgin = table[table["state"] == "virgin"]
    options = {
        "ultimate_fraction": settings["ultimate_fraction"],
        "min_fraction": settings["min_level_fraction"],
    }
    for formulation, group in virgin.groupby("formulation", sort=True):
        mono = group[group["kind"] == "monotonic"]
        ultimate = mono.get("ultimate_strain_1", pd.Series(dtype=float)).dropna().to_numpy()
        unloading = group[group["kind"] == "loading_unloading"]
        used = cfg.tests[
            (cfg.tests["kind"] == "cyclic")
            & (cfg.tests["state"] == "virgin")
            & cfg.tests["specimen_id"].map(cfg.specimens["formulation"]).eq(formulation)
        ]
        base = {
            "formulation": formulation,
            "n_monotonic": int(len(mono)),
            "n_with_ultimate": int(len(ultimate)),
            "used_strain_max": ", ".join(f"{v:g}" for v in used["strain_max"]),
            "used_strain_min": ", ".join(f"{v:g}" for v in used["strain_min"]),
        }
        if len(ultimate):
            eps_max = cyclic.recommend_strain_levels(ultimate, **options)["strain_max"]
            candidates = [("80 % of mean ultimate strain", eps_max, ultimate)]
        else:
            candidates = [
                (f"unloading test {t}", round(m, 2), None)
                for t, m in zip(unloading["test_id"], unloading["max_strain_1"], strict=True)
            ]
        for basis, eps_max, ult in candidates:
            near = unloading[np.isclose(unloading["max_strain_1"], eps_max, atol=0.005)]
            residuals = near.get("residual_strain_1", pd.Series(dtype=float)).dropna()
            residual = float(residuals.mean()) if len(residuals) else None
            if ult is not None:
                rec = cyclic.recommend_strain_levels(ult, residual_strain=residual, **options)
            else:
                rec = cyclic.recommend_strain_levels(
                    residual_strain=residual, strain_max=eps_max, **options
                )
            row = {**base, "basis": basis, "residual_strain_1": residual}
            row.update({f"recommended_{k}": v for k, v in rec.items()})
            rows.append(row)
    return pd.DataFrame(rows)


def _ageing(cfg: WorkflowConfig, results_dir: Path) -> pd.DataFrame:
    """Virgin-vs-aged change per cycle and on average for every specimen with both."""
    tests = cfg.tests[cfg.tests["kind"] == "cyclic"]
    frames = []
    for specimen_id, group in tests.groupby("specimen_id", sort=True):
        states = dict(zip(group["state"], group["test_id"], strict=False))
        if not {"virgin", "aged"} <= states.keys():
            continue
        virgin, aged = (
            read_csv(results_dir / states[s] / "cycles.csv", "a per-cycle table")
            for s in ("virgin", "aged")
        )
        comparison = cyclic.compare_states(virgin, aged)
        comparison.insert(0, "specimen_id", specimen_id)
        frames.append(comparison)
    if not frames:
        return pd.DataFrame(columns=["specimen_id"])
    return pd.concat(frames, ignore_index=True)
