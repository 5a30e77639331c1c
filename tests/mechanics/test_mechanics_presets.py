"""mechanics.presets: the published parameter sets of Tables 5.1 and 6.1."""

import json
from importlib import resources

import pytest

from mechanics import EndochronicParameters, presets


def test_names_lists_the_four_presets():
    assert presets.names() == ["85-00", "85-15", "85-15-ch5", "85-30"]


@pytest.mark.parametrize(
    ("name", "shape"),
    [("85-00", (1, 2, 1)), ("85-15", (1, 3, 1)), ("85-30", (1, 3, 1)), ("85-15-ch5", (1, 3, 1))],
)
def test_presets_load_with_the_tables_sizes(name, shape):
    params = presets.load(name)
    assert isinstance(params, EndochronicParameters)
    assert (params.M, params.N, params.P) == shape
    assert params.damage is True


def test_table_values_are_stored_as_printed():
    # Spot checks against Table 6.1 (85-30 column) and Table 5.1.
    p30 = presets.load("85-30")
    assert (p30.mu, p30.alpha) == ((0.0808,), (17.4232,))
    assert p30.branch_mu == ((12.1770,), (0.0039,), (0.6204,))
    assert p30.gamma == (0.0018, 0.0622, 0.2388)
    assert (p30.c, p30.s, p30.beta_c, p30.beta_s, p30.m, p30.p) == (
        591.1894,
        5.9671,
        2.0906,
        5.7283,
        0.0195,
        0.3208,
    )
    ch5 = presets.load("85-15-ch5")
    assert ch5.branch_alpha == ((1.0454,), (1.2841,), (1.1829,))
    assert (ch5.c, ch5.s, ch5.beta_c, ch5.beta_s, ch5.m, ch5.p) == (
        11.1679,
        1.8178,
        423.9661,
        5.5234,
        0.0764,
        0.6429,
    )


def test_strain_offset_only_where_the_thesis_gives_one():
    assert presets.strain_offset("85-15-ch5") == 0.012
    for name in ("85-00", "85-15", "85-30"):
        assert presets.strain_offset(name) is None


@pytest.mark.parametrize("name", ["85-00", "85-15", "85-30", "85-15-ch5"])
def test_metadata_names_the_source_table(name):
    meta = presets.metadata(name)
    assert meta["name"] == name
    assert ("Table 5.1" if name.endswith("ch5") else "Table 6.1") in meta["source"]
    assert meta["formulation"] == name[:5]
    assert "parameters" not in meta


def test_preset_files_are_package_data_with_valid_parameters():
    folder = resources.files("mechanics.presets")
    for name in presets.names():
        document = json.loads(folder.joinpath(f"{name}.json").read_text("utf-8"))
        EndochronicParameters.from_dict(document["parameters"])


def test_unknown_preset_lists_available_names():
    with pytest.raises(KeyError) as error:
        presets.load("85-45")
    message = str(error.value)
    assert "'85-45'" in message
    assert "85-00, 85-15, 85-15-ch5, 85-30" in message
    with pytest.raises(ValueError, match="available presets"):
        presets.strain_offset("nope")
