"""Published parameter sets of the endochronic-damage model (thesis Tables 5.1 and 6.1).

Each preset is a JSON file ``mechanics/presets/<name>.json`` (package data) holding the
``parameters`` (fields of :class:`mechanics.EndochronicParameters`), the thesis table it
comes from (``source``), the ``formulation`` and, when the thesis gives one, the
machine/specimen mismatch ``strain_offset`` :math:`\\epsilon_o` of Eq. 5.41 (model strain =
experimental strain − :math:`\\epsilon_o`).

- ``"85-00"``, ``"85-15"``, ``"85-30"``: Table 6.1 (virgin cyclic + monotonic data);
  N = 2, 3, 3 branches, M = P = 1.
- ``"85-15-ch5"``: Table 5.1 (cyclic data of 85-15-05 only), :math:`\\epsilon_o = 1.2\\,\\%`.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

from mechanics._errors import MechanicsError
from mechanics._parameters import EndochronicParameters

__all__ = ["UnknownPresetError", "load", "metadata", "names", "strain_offset"]


class UnknownPresetError(KeyError, MechanicsError):
    """No preset of that name; the message lists the available names."""

    def __str__(self) -> str:
        return str(self.args[0])


def names() -> list[str]:
    """Names of the available presets, sorted."""
    return sorted(
        entry.name.removesuffix(".json")
        for entry in resources.files(__name__).iterdir()
        if entry.name.endswith(".json")
    )


@cache
def _document(name: str) -> dict[str, Any]:
    available = names()
    if name not in available:
        raise UnknownPresetError(
            f"unknown parameter preset {name!r}; available presets: {', '.join(available)}"
        )
    return json.loads(resources.files(__name__).joinpath(f"{name}.json").read_text("utf-8"))


def load(name: str) -> EndochronicParameters:
    """The parameter set of a preset.

    Parameters
    ----------
    name : str
        One of :func:`names`: ``"85-00"``, ``"85-15"``, ``"85-30"``, ``"85-15-ch5"``.

    Returns
    -------
    EndochronicParameters

    Raises
    ------
    UnknownPresetError
        (a ``KeyError`` and a :class:`~mechanics.MechanicsError`) for an unknown name,
        listing the available ones.
    """
    return EndochronicParameters.from_dict(_document(name)["parameters"])


def strain_offset(name: str) -> float | None:
    """Machine/specimen mismatch offset :math:`\\epsilon_o` of a preset (Eq. 5.41), or
    ``None`` when its table gives none (Table 6.1)."""
    return _document(name)["strain_offset"]


def metadata(name: str) -> dict[str, Any]:
    """Everything in the preset file except the parameters: ``name``, ``source``,
    ``formulation``, ``strain_offset`` and a note on the offset."""
    return {key: value for key, value in _document(name).items() if key != "parameters"}
