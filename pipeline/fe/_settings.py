"""Settings of the FE stage: the ``fe:`` config block, the test programme and the CT grid."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from pipeline._errors import InputError
from pipeline.calibration import formulation_tests
from pipeline.config import WorkflowConfig


def fe_settings(cfg: WorkflowConfig) -> dict[str, Any]:
    """The ``fe:`` block of the config with the defaults of the JSON schema filled in.

    ``config/schema/config.schema.json`` is the single home of the defaults;
    :func:`pipeline.config.load_config` has validated the block and filled them in.
    """
    return dict(cfg.config["fe"])


def cyclic_programme(cfg: WorkflowConfig, formulation: str) -> dict[str, Any]:
    """The formulation's first virgin cyclic test: levels, cycles and specimen size.

    Returns a dict with ``test_id``, ``specimen_id``, ``strain_max``, ``strain_min``,
    ``n_cycles``, ``height_mm`` and ``diameter_mm`` (from the test and specimen sheets).
    """
    ids = formulation_tests(cfg, formulation, ["cyclic"])
    if not ids:
        raise InputError(
            f"no virgin cyclic test of formulation '{formulation}' for the FE test programme",
            cfg.config["tests"],
        )
    row = cfg.test(ids[0])
    height, diameter = specimen_size(cfg, ids[0])
    return {
        "test_id": ids[0],
        "specimen_id": str(row["specimen_id"]),
        "strain_max": float(row["strain_max"]),
        "strain_min": float(row["strain_min"]),
        "n_cycles": int(row["n_cycles"]),
        "height_mm": height,
        "diameter_mm": diameter,
    }


def specimen_size(cfg: WorkflowConfig, test_id: str) -> tuple[float, float]:
    """Height and diameter (mm) of a test's specimen; a height in the test sheet wins."""
    row = cfg.test(test_id)
    specimen = cfg.specimen(row["specimen_id"])
    height = row.get("height_mm")
    height = specimen["height_mm"] if pd.isna(height) else height
    return float(height), float(specimen["diameter_mm"])


def tessellation_geometry(cfg: WorkflowConfig, specimen_id: str, diameter_mm: float) -> dict:
    r"""The CT tessellation of config ``ct.tessellation``, scaled to the FE specimen.

    Rule: the rings are scaled by :math:`s = D_\mathrm{FE} / D_\mathrm{CT}`, with
    :math:`D_\mathrm{CT}` the diameter of the scanned object: a phantom's ``diameter_mm``
    (config ``ct.phantoms``) for the specimen's first phantom scan, else the specimen
    itself (:math:`s = 1`, a real scan of the tested specimen). ``ring_width_mm`` and
    ``r_max_mm`` are multiplied by :math:`s` (without ``r_max_mm``: whole rings over the
    FE specimen's radius, as ``ct-tessellate`` takes it from the fitted radius); discs
    and sectors are counts and stay, so FE ring :math:`k` lies at the same fraction of the
    radius as CT ring :math:`k`.

    Returns
    -------
    dict
        ``n_discs``, ``n_sectors``, ``ring_width_mm``, ``r_max_mm`` (the scaled ones)
        and ``scale``.
    """
    tess = cfg.config["ct"]["tessellation"]
    phantoms = cfg.config["ct"]["phantoms"]
    scans = cfg.scans
    column = "specimen_id" if "specimen_id" in scans.columns else "specimen"
    scanned = [s for s in scans.index[scans[column] == specimen_id] if s in phantoms]
    scale = diameter_mm / float(phantoms[scanned[0]]["diameter_mm"]) if scanned else 1.0
    width = float(tess["ring_width_mm"]) * scale
    if tess["r_max_mm"] is None:
        # As ct-tessellate without r_max (pipeline.ct.ring_r_max): whole rings over R.
        r_max = width * max(1, math.ceil(diameter_mm / 2 / width - 1e-9))
    else:
        r_max = float(tess["r_max_mm"]) * scale
    return {
        "n_discs": int(tess["n_discs"]),
        "n_sectors": int(tess["n_sectors"]),
        "ring_width_mm": width,
        "r_max_mm": r_max,
        "scale": scale,
    }
