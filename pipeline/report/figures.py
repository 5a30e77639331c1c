"""Figure folders of the contact-law and packing-solver sections of the report.

``compax contact-figures``, ``compax packing-figures`` and ``compax plastic-compaction``
(rules ``contact_figures``, ``packing_figures`` and ``plastic_compaction``) call
:func:`write_contact_figures`, :func:`write_packing_figures` and
:func:`write_plastic_figures`: each runs its figure maker into a temporary folder, indexes
the figures in ``figures.json`` with a provenance record and moves the folder into place.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from pipeline.io import atomic_directory, provenance, write_json_atomic

__all__ = ["write_contact_figures", "write_packing_figures", "write_plastic_figures"]


def write_contact_figures(out: str | Path) -> list[dict]:
    """Curves of the contact laws (Figs 2.9, 3.19-3.21) in the folder ``out``.

    F/(πR²), a/R and the normalized hardness against γ/2R for the rubber sphere of Ch. 2
    (Hertz, nonlocal, 2/3/4-term corrections) and the semi-mechanistic law at the
    smallest and largest λ of Table 3.2. Returns the index of the figures.
    """
    from pipeline.report._contact_figures import contact_figures

    return _write_figures(contact_figures, Path(out))


def write_packing_figures(out: str | Path) -> list[dict]:
    """Packing-solver curves (single particles of Fig. 2.6, a small die compaction) in the
    folder ``out``. Returns the index of the figures."""
    from pipeline.report._packing_figures import packing_figures

    return _write_figures(packing_figures, Path(out))


def write_plastic_figures(
    out: str | Path, settings: dict[str, Any], *, progress: bool = True
) -> dict[str, Any]:
    """Elasto-plastic die compaction (issue 25) of one small packing in the folder ``out``.

    Runs the similarity solution, the semi-mechanistic DC law and Hertz on the same packing
    of MCC-like spheres, loading to ``settings["target_density"]`` and unloading, and writes
    the pressure-density, Heckel and contact-state figures, each run's dataset
    (``compaction_<law>.nc``) and ``summary.csv``, all with the provenance of ``settings``
    (the ``packing.plastic`` config block).

    Returns
    -------
    dict
        ``figures`` (the index) and ``summary`` (the table of
        :func:`pipeline.report._plastic_figures.plastic_summary`).

    Raises
    ------
    InputError
        A setting out of range, or a target density the packing cannot be compacted to.
    """
    from pipeline.report._plastic_figures import PLASTIC_MATERIAL, plastic_figures

    out = Path(out)
    record = provenance(
        config={"packing": {"plastic": dict(settings)}, "material": dict(PLASTIC_MATERIAL)}
    )
    with atomic_directory(out) as tmp:
        done = plastic_figures(tmp, settings, record, progress)
        for figure in done["figures"]:
            figure["path"] = Path(figure["path"]).name
        write_json_atomic(tmp / "figures.json", {"figures": done["figures"], "provenance": record})
    return done


def _write_figures(make: Callable[[Path], list[dict]], out: Path) -> list[dict]:
    """Run a figure maker into a temporary folder; index it; move it into place."""
    with atomic_directory(out) as tmp:
        figures = make(tmp)
        for figure in figures:
            figure["path"] = Path(figure["path"]).name
        write_json_atomic(tmp / "figures.json", {"figures": figures, "provenance": provenance()})
    return figures
