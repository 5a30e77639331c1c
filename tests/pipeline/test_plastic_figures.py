"""The report's elasto-plastic die compaction (issue 25) on a tiny run: files, summary, errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from pipeline import InputError
from pipeline.cli import main
from pipeline.report.figures import write_plastic_figures

TINY = {"particles": 6, "seed": 1, "target_density": 0.7, "loading_steps": 3, "unloading_steps": 2}
LAWS = ("hertz", "similarity", "semimechanistic")
PLASTIC_ATTRS = ("max_density", "springback", "residual_wall_pressure_MPa", "energy_balance_error")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("plastic") / "packing_plastic"
    done = write_plastic_figures(out, TINY, progress=False)
    return out, done


@pytest.mark.slow
def test_figures_data_and_index_are_written(run):
    out, done = run
    index = json.loads((out / "figures.json").read_text())
    names = [f["path"] for f in index["figures"]]
    assert names == ["plastic_pressure.png", "plastic_heckel.png", "plastic_states.png"]
    assert index["provenance"]["config"]["packing"]["plastic"] == TINY
    for name in names:
        assert (out / name).stat().st_size > 10_000
    assert [f["path"] for f in done["figures"]] == names
    for law in LAWS:
        ds = xr.load_dataset(out / f"compaction_{law}.nc")
        assert json.loads(ds.attrs["provenance"])["config"]["packing"]["plastic"] == TINY
        assert ds.attrs["particles"] == TINY["particles"]
        assert {"loading", "unloading"} <= set(ds.phase.values)


@pytest.mark.slow
def test_summary_is_finite_and_matches_the_datasets(run):
    out, done = run
    summary = pd.read_csv(out / "summary.csv", comment="#").set_index("law")
    assert list(summary.index) == list(LAWS)
    pd.testing.assert_frame_equal(summary, done["summary"].set_index("law"), rtol=1e-9)
    for law in LAWS[1:]:
        ds = xr.load_dataset(out / f"compaction_{law}.nc")
        row = summary.loc[law]
        for name in PLASTIC_ATTRS:
            assert np.isfinite(row[name]), (law, name)
            assert row[name] == pytest.approx(ds.attrs[name], rel=1e-9), (law, name)
        assert row["max_density"] == pytest.approx(TINY["target_density"])
        assert 0.0 < row["springback"] < 1.0
        assert row["energy_balance_error"] < 0.2
        fitted = "heckel_yield_pressure_MPa" in ds.attrs  # needs 3 steps in its window
        assert np.isfinite(row["heckel_yield_pressure_MPa"]) == fitted
        if fitted:
            assert row["heckel_r2"] == pytest.approx(ds.attrs["heckel_r2"])
    assert (summary["wall_time_s"] > 0).all()
    hertz = summary.loc["hertz"]
    assert np.isnan(hertz["springback"]) and np.isnan(hertz["heckel_yield_pressure_MPa"])
    assert hertz["max_punch_pressure_MPa"] > summary.loc["similarity", "max_punch_pressure_MPa"]


@pytest.mark.parametrize(
    ("field", "value", "needle"),
    [
        ("particles", 2, "2 is less than the minimum of 4"),
        ("loading_steps", 0, "0 is less than the minimum of 1"),
        ("target_density", 1.2, "1.2 is greater than or equal to the maximum of 1"),
        ("seed", 0.5, "0.5 is not of type 'integer'"),
    ],
)
def test_bad_settings_name_the_field(tmp_path, field, value, needle):
    with pytest.raises(InputError, match=rf"^field 'packing\.plastic\.{field}': {needle}$"):
        write_plastic_figures(tmp_path / "out", {**TINY, field: value}, progress=False)
    assert not (tmp_path / "out").exists()


def test_bad_flag_is_one_line_and_exit_2(tmp_path, capsys):
    code = main(["plastic-compaction", "--out", str(tmp_path / "out"), "--particles", "1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert err == (
        "compax plastic-compaction: error: field 'packing.plastic.particles': "
        "1 is less than the minimum of 4"
    )
    assert not (tmp_path / "out").exists()
