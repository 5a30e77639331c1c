"""Units of the mechanical test columns and their conversion to s, mm and N.

A unit is always read from the file (a units row, a ``(unit)`` in a column name or a
``_unit`` suffix) or declared in the test sheet; nothing is assumed. Unit symbols are
matched exactly, case included, against the table below: SI prefixes differ by case
(``mN`` and ``MN``, ``mm`` and ``Mm``, ``ms`` and ``Ms``), so ``MN`` is never read as
``mN``. Spelled-out words (``sec``, ``Seconds``, ``inch``) have no such collision and are
matched whatever their case.
"""

from __future__ import annotations

from pathlib import Path

from pipeline._errors import InputError

LBF_N = 4.4482216152605  # pound-force in newton (exact by definition of lbf)
INCH_MM = 25.4

#: Factor from each accepted symbol (exact spelling, case-sensitive) to s, mm or N.
SYMBOLS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0},
    "displacement": {"mm": 1.0, "µm": 1e-3, "um": 1e-3, "cm": 10.0, "m": 1e3, "in": INCH_MM},
    "force": {
        "N": 1.0,
        "mN": 1e-3,
        "daN": 10.0,
        "kN": 1e3,
        "KN": 1e3,  # some machine software writes kilonewton so; K is no SI prefix
        "MN": 1e6,
        "lbf": LBF_N,
        "kip": 1e3 * LBF_N,
    },
}

#: Factor from each accepted word (any case) to s, mm or N.
WORDS: dict[str, dict[str, float]] = {
    "time": {
        "sec": 1.0,
        "secs": 1.0,
        "second": 1.0,
        "seconds": 1.0,
        "msec": 1e-3,
        "mins": 60.0,
        "minute": 60.0,
        "minutes": 60.0,
        "hr": 3600.0,
        "hrs": 3600.0,
        "hour": 3600.0,
        "hours": 3600.0,
    },
    "displacement": {"inch": INCH_MM, "inches": INCH_MM},
    "force": {"lb": LBF_N, "lbs": LBF_N, "newton": 1.0, "newtons": 1.0},
}

QUANTITIES = tuple(SYMBOLS)


def accepted_units(quantity: str) -> list[str]:
    """Every accepted spelling of a unit of ``quantity``, symbols first."""
    return [*SYMBOLS[quantity], *WORDS[quantity]]


def unit_factor(quantity: str, unit: str, column: str, path: str | Path | None = None) -> float:
    """Factor converting ``unit`` of ``quantity`` ("time", "displacement", "force") to s/mm/N.

    ``unit`` may be wrapped in parentheses or brackets (``"(kN)"``); the Greek mu (U+03BC)
    counts as the micro sign.

    Raises
    ------
    pipeline.InputError
        If the unit is not in the table; the message names the file, the column, the unit
        found and every accepted spelling.
    """
    key = unit.strip().strip("()[]").strip().replace("μ", "µ")
    factor = SYMBOLS[quantity].get(key, WORDS[quantity].get(key.lower()))
    if factor is None:
        hint = ""
        near = [s for s in SYMBOLS[quantity] if s.lower() == key.lower() and s != key]
        if near:
            hint = f" (unit symbols are case-sensitive: did you mean {near[0]!r}?)"
        raise InputError(
            f"unknown {quantity} unit {unit!r} in column {column!r}{hint}; accepted units: "
            f"{', '.join(accepted_units(quantity))}",
            path,
        )
    return factor
