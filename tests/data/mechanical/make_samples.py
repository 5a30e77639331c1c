"""Regenerate the sample mechanical test files of this folder (reproducible, no randomness).

Run from the repository root once compax is installed (``make setup``):
``.venv/bin/python tests/data/mechanical/make_samples.py``.

Every sample holds the same known test, `ground_truth`: a strain-controlled compressive
loading-unloading of specimen 85-00-01 (thesis Table 4.2: h0 = 27.17 mm, D0 = 25.68 mm)
at the thesis's strain rate of 0.001 /s (Ch. 4.2.2) to 5 % strain and back, with forces
within the 500 N load cell. The crosshead reads 0.35 mm at the start, so that readers
and `to_nominal` are checked for measuring displacement from the first sample.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pipeline.io.mechanical import write_bluehill_csv, write_mts_csv, write_tidy_csv

HERE = Path(__file__).resolve().parent
HEIGHT_MM = 27.17
DIAMETER_MM = 25.68
STRAIN_RATE = 1e-3  # 1/s
STRAIN_MAX = 0.05
RESIDUAL_STRAIN = 0.02
STRESS_PEAK_MPA = 0.8
OFFSET_MM = 0.35
DT_S = 0.5

MTS_HEADER = {
    "Test Run Name": "85-00-01 loading-unloading",
    "Specimen": "85-00-01",
    "Test Date": "2019-03-14",
    "Station": "MTS Criterion C43, 500 N load cell",
    "Specimen Height": "27.17 mm",
}
BLUEHILL_HEADER = {
    "Sample Name": "85-00",
    "Method": "Compression 0.001 per s",
    "Results Table 1": [
        ["Specimen label", "Diameter", "Height", "Maximum Load"],
        ["", "(mm)", "(mm)", "(N)"],
        ["85-00-01", "25.68", "27.17", "414.3"],
    ],
    "Raw Data": [],
}

#: file name -> (expected format, writer, writer options, text transforms, units found)
SAMPLES = {
    "mts_kN_mm.csv": (
        "mts",
        write_mts_csv,
        {"metadata": MTS_HEADER},
        (),
        {"time": "sec", "displacement": "mm", "force": "kN"},
    ),
    "mts_lbf_in_tab_bom.csv": (
        "mts",
        write_mts_csv,
        {
            "metadata": MTS_HEADER,
            "names": ("Running Time", "Axial Displacement", "Axial Force"),
            "time_unit": "s",
            "displacement_unit": "in",
            "force_unit": "lbf",
            "delimiter": "\t",
        },
        ("bom", "trailing_blank_lines"),
        {"time": "s", "displacement": "in", "force": "lbf"},
    ),
    "mts_N_ms_semicolon_decimal_comma.csv": (
        "mts",
        write_mts_csv,
        {
            "metadata": MTS_HEADER,
            "names": ("Time", "Extension", "Load"),
            "time_unit": "ms",
            "force_unit": "N",
            "delimiter": ";",
        },
        ("decimal_comma", "unquote"),
        {"time": "ms", "displacement": "mm", "force": "N"},
    ),
    "bluehill_inline_N_mm.csv": (
        "bluehill",
        write_bluehill_csv,
        {"metadata": BLUEHILL_HEADER, "header_style": "inline"},
        (),
        {"time": "s", "displacement": "mm", "force": "N"},
    ),
    "bluehill_units_row_kN_in.csv": (
        "bluehill",
        write_bluehill_csv,
        {
            "metadata": BLUEHILL_HEADER,
            "header_style": "units_row",
            "time_unit": "min",
            "displacement_unit": "in",
            "force_unit": "kN",
        },
        ("trailing_blank_lines",),
        {"time": "min", "displacement": "in", "force": "kN"},
    ),
    "tidy.csv": (
        "tidy",
        write_tidy_csv,
        {"metadata": {"specimen": "85-00-01", "source": "compax make_samples.py"}},
        (),
        {"time": "s", "displacement": "mm", "force": "N"},
    ),
}


def ground_truth() -> dict[str, np.ndarray]:
    """The test every sample holds, compax convention: strain, stress, time, d, F."""
    t = np.arange(0.0, 2.0 * STRAIN_MAX / STRAIN_RATE + DT_S / 2, DT_S)
    strain = np.minimum(STRAIN_RATE * t, 2.0 * STRAIN_MAX - STRAIN_RATE * t)
    loading = t <= STRAIN_MAX / STRAIN_RATE
    saturation = 1.0 - np.exp(-STRAIN_MAX / 0.02)
    stress = np.where(
        loading,
        STRESS_PEAK_MPA * (1.0 - np.exp(-strain / 0.02)) / saturation,
        STRESS_PEAK_MPA
        * (np.clip(strain - RESIDUAL_STRAIN, 0.0, None) / (STRAIN_MAX - RESIDUAL_STRAIN)) ** 2,
    )
    area_mm2 = np.pi * DIAMETER_MM**2 / 4.0
    return {
        "time_s": t,
        "strain_1": strain,
        "stress_MPa": stress,
        "displacement_mm": OFFSET_MM + strain * HEIGHT_MM,
        "force_N": stress * area_mm2,
    }


def _transform(text: str, transforms: tuple[str, ...], delimiter: str) -> str:
    lines = text.splitlines()
    if "decimal_comma" in transforms:
        # Only data lines: their cells are all numbers once the quotes are gone.
        def is_data(line: str) -> bool:
            return all(
                cell.strip('"')
                .replace("e-", "e")
                .lstrip("-")
                .replace(".", "")
                .replace("e", "")
                .isdigit()
                for cell in line.split(delimiter)
            )

        lines = [line.replace(".", ",") if is_data(line) else line for line in lines]
    if "unquote" in transforms:
        lines = [line.replace('"', "") for line in lines]
    text = "\r\n".join(lines) + "\r\n"
    if "trailing_blank_lines" in transforms:
        text += "\r\n\r\n  \r\n"
    if "bom" in transforms:
        text = "\ufeff" + text
    return text


def main(out_dir: Path = HERE) -> list[Path]:
    """Write every sample into ``out_dir``; return the paths written."""
    truth = ground_truth()
    written = []
    for name, (_, writer, options, transforms, _) in SAMPLES.items():
        path = Path(out_dir) / name
        writer(path, truth["time_s"], truth["displacement_mm"], truth["force_N"], **options)
        if transforms:
            text = path.read_text(encoding="utf-8")
            delimiter = options.get("delimiter", ",")
            path.write_bytes(_transform(text, transforms, delimiter).encode("utf-8"))
        written.append(path)
    return written


if __name__ == "__main__":
    for path in main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE):
        print(path)
