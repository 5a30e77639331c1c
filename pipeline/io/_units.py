"""Units of the mechanical test columns and their conversion to s, mm and N.

A unit is always read from the file (a units row, a ``(unit)`` in a column name or a
``_unit`` suffix); nothing is assumed. Unit names are matched case-insensitively.
"""

from __future__ import annotations

from pathlib import Path

from pipeline._errors import InputError

LBF_N = 4.4482216152605  # pound-force in newton (exact by definition of lbf)
INCH_MM = 25.4

#: Factor from each accepted unit to the compax unit of the quantity (s, mm, N).
FACTORS: dict[str, dict[str, float]] = {
    "time": {
        "s": 1.0,
        "sec": 1.0,
        "secs": 1.0,
        "second": 1.0,
        "seconds": 1.0,
        "ms": 1e-3,
        "msec": 1e-3,
        "min": 60.0,
        "mins": 60.0,
        "minute": 60.0,
        "minutes": 60.0,
        "h": 3600.0,
        "hr": 3600.0,
    },
    "displacement": {
        "mm": 1.0,
        "µm": 1e-3,
        "um": 1e-3,
        "cm": 10.0,
        "m": 1e3,
        "in": INCH_MM,
        "inch": INCH_MM,
        "inches": INCH_MM,
    },
    "force": {
        "n": 1.0,
        "mn": 1e-3,
        "kn": 1e3,
        "lbf": LBF_N,
        "lb": LBF_N,
        "kip": 1e3 * LBF_N,
    },
}

#: Spelling used when a writer puts a unit into a file.
CANONICAL = {"n": "N", "mn": "mN", "kn": "kN"}


def unit_factor(quantity: str, unit: str, column: str, path: str | Path | None = None) -> float:
    """Factor converting ``unit`` of ``quantity`` ("time", "displacement", "force") to s/mm/N.

    Raises
    ------
    pipeline.InputError
        If the unit is not one of the accepted units; the message names the file, the
        column, the unit found and the accepted units.
    """
    key = unit.strip().strip("()[]").strip().lower().replace("μ", "µ")
    try:
        return FACTORS[quantity][key]
    except KeyError:
        accepted = ", ".join(CANONICAL.get(name, name) for name in FACTORS[quantity])
        raise InputError(
            f"unknown {quantity} unit {unit!r} in column {column!r}; accepted units: {accepted}",
            path,
        ) from None


def spelled(unit: str) -> str:
    """The spelling of an accepted unit as the writers put it into a file (``kN``, ``mm``)."""
    return CANONICAL.get(unit.lower(), unit)
