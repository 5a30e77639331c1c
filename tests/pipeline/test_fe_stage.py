"""FE stage glue: bias table, FE fields on the CT grid, and ``compax fe-specimen`` on bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import mechanics
from mechanics.fe import SpecimenOptions, simulate_specimen, specimen_mesh
from mechanics.material import EndochronicDamage, homogeneous_uniaxial
from pipeline.cli import main
from pipeline.ct import radial_tessellation
from pipeline.fe import METRICS, bias_table, ct_grid
from pipeline.io import provenance, write_netcdf_atomic

REPO = Path(__file__).resolve().parents[2]
HEIGHT, DIAMETER = 27.0, 25.7
LEVELS = (0.16, 0.08)


@pytest.fixture(scope="module")
def programme():
    """The 85-15 preset on a 2-cycle programme: bonded FE (4 x 4 cells) and homogeneous."""
    strain = mechanics.cyclic_path(*LEVELS, n_cycles=2, step=0.008)
    material = EndochronicDamage(mechanics.presets.load("85-15"), bulk_modulus=0.0)
    result = simulate_specimen(
        material,
        strain,
        height_mm=HEIGHT,
        diameter_mm=DIAMETER,
        platens="bonded",
        mesh=specimen_mesh(HEIGHT, DIAMETER, n_radial=4, n_axial=4),
        options=SpecimenOptions(max_iterations=40),
        progress=False,
    )
    return strain, homogeneous_uniaxial(material, strain), result


def test_bias_table_columns_and_sign(programme):
    strain, homogeneous, result = programme
    table = bias_table(strain, homogeneous, result.curve["stress_MPa"].values, *LEVELS)
    expected = ["cycle"] + [
        f"{m}_{kind}" for m in METRICS for kind in ("homogeneous", "fe", "difference_pct")
    ]
    assert list(table.columns) == expected
    assert list(table["cycle"]) == [1, 2]
    first = table.iloc[0]
    # held faces stiffen the specimen: the first peak is above the homogeneous one
    assert first["peak_stress_MPa_fe"] > first["peak_stress_MPa_homogeneous"]
    assert first["peak_stress_MPa_difference_pct"] == pytest.approx(
        100.0 * (first["peak_stress_MPa_fe"] / first["peak_stress_MPa_homogeneous"] - 1.0)
    )


def test_identical_responses_have_no_bias(programme):
    strain, homogeneous, _ = programme
    table = bias_table(strain, homogeneous, homogeneous, *LEVELS)
    assert np.all(table.filter(like="_difference_pct").to_numpy() == 0.0)


def test_ct_grid_has_the_dimensions_of_the_ct_tessellation(programme, tmp_path):
    _, _, result = programme
    geometry = {"n_discs": 3, "n_sectors": 4, "ring_width_mm": 0.1, "r_max_mm": 0.4}
    z, y, x = np.meshgrid(np.arange(12), np.arange(24), np.arange(24), indexing="ij")
    labels = np.where(np.hypot(y - 11.5, x - 11.5) < 9.0, 2, 0).astype(np.uint8)
    ct = radial_tessellation(labels, 0.05, **geometry)
    scale = DIAMETER / (2 * 9.0 * 0.05)  # the FE specimen over the scanned diameter
    scaled = {
        **geometry,
        "ring_width_mm": geometry["ring_width_mm"] * scale,
        "r_max_mm": geometry["r_max_mm"] * scale,
    }
    grid = ct_grid(result, scaled, n_cycles=2)
    path = tmp_path / "tessellation.nc"
    write_netcdf_atomic(path, grid, provenance())
    with xr.open_dataset(path, engine="netcdf4") as written:
        for dim in ("disc", "sector", "ring", "ring_edge"):
            assert written.sizes[dim] == ct.sizes[dim]
        assert written["damage"].dims == ("state", *ct["volume_fraction"].dims[1:])
        assert list(written["state"].values) == ["peak_cycle_1", "peak_cycle_2", "end"]
        assert np.array_equal(written["ring"].values, ct["ring"].values)
        assert np.allclose(written["ring_edge_mm"].values, scale * ct["ring_edge_mm"].values)
        assert np.isfinite(written["equivalent_strain"].values).all()
        for name in ("damage", "equivalent_strain", "stress_zz_MPa"):
            assert {"units", "long_name"} <= set(written[name].attrs)


@pytest.fixture()
def project(tmp_path, monkeypatch):
    shutil.copytree(REPO / "config", tmp_path / "config")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _fe_specimen(*extra: str, calibration: str = "result.json") -> list[str]:
    return ["fe-specimen", "--formulation", "85-15", "--calibration", calibration,
            "--out-dir", "out", "--no-progress", *extra]  # fmt: skip


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (None, "No such file"),
        ("{not json", "cannot read a calibration result"),
        ('{"a": 1}', "cannot read a calibration result"),
    ],
    ids=["missing", "malformed", "not-a-result"],
)
def test_bad_calibration_file(project, capsys, text, needle):
    if text is not None:
        (project / "result.json").write_text(text)
    assert main(_fe_specimen()) == 2
    err = _one_line(capsys)
    assert "result.json" in err and needle in err
    assert not (project / "out").exists()


def test_too_coarse_mesh_flag(project, capsys):
    # checked before the calibration is read: the missing result.json is never reached
    assert main(_fe_specimen("--n-radial", "2")) == 2
    err = _one_line(capsys)
    assert "config/config.yaml" in err and "too coarse" in err and "n_radial = 2" in err
    assert not (project / "out").exists()


def test_too_coarse_mesh_in_config(project, capsys):
    path = project / "config" / "config.yaml"
    config = yaml.safe_load(path.read_text())
    config["fe"]["n_axial"] = 3
    path.write_text(yaml.safe_dump(config))
    assert main(_fe_specimen()) == 2
    err = _one_line(capsys)
    assert "config/config.yaml" in err and "n_axial" in err
    assert not (project / "out").exists()
