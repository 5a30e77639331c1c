"""Calibration stage on a tiny synthetic dataset: CLI sub-commands, report context, rules."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from pipeline import InputError
from pipeline.cli import build_parser
from pipeline.report._calibration import calibration_context

REPO = Path(__file__).resolve().parents[2]

TINY_TESTS = """\
test_id\tspecimen_id\tstate\tkind\tpath\tformat\tstrain_max\tstrain_min\tn_cycles\theight_mm
m1\t85-15-01\tvirgin\tmonotonic\tresources/demo/tests/m1.csv\tmts\t0.30\t\t\t
lu\t85-15-03\tvirgin\tloading_unloading\tresources/demo/tests/lu.csv\tmts\t0.16\t\t\t
cy\t85-15-05\tvirgin\tcyclic\tresources/demo/tests/cy.csv\tmts\t0.16\t0.08\t3\t
"""

FAST = {
    "n_starts": 2,
    "max_nfev": 150,
    "strain_step": 0.002,
    "n_refine": 1,
    "refine_nfev": 40,
    "workers": 1,
    "sensitivity": {"relative_change": 0.25, "sobol_samples": 4, "sobol_range": 0.2},
}


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, check=False)


def _compax(argv: list[str]) -> int:
    """A sub-command without the error boundary of ``main``: bad input raises."""
    args = build_parser().parse_args(argv)
    return args.func(args)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("tiny-calibration")
    shutil.copytree(REPO / "config", root / "config")
    (root / "config" / "tests.tsv").write_text(TINY_TESTS)
    config = yaml.safe_load((root / "config" / "config.yaml").read_text())
    config["calibration"] = FAST
    (root / "config" / "config.yaml").write_text(yaml.safe_dump(config))
    done = _run([sys.executable, "-m", "pipeline.cli", "demo-data", "--quiet"], root)
    assert done.returncode == 0, done.stderr
    targets = [f"results/tests/{t}/curve.nc" for t in ("m1", "lu", "cy")]
    run = _run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
                "--cores", "2", *targets], root)  # fmt: skip
    assert run.returncode == 0, run.stderr[-4000:]
    return root


@pytest.fixture(scope="module")
def calibrated(workdir, request) -> Path:
    import os

    old = os.getcwd()
    os.chdir(workdir)
    request.addfinalizer(lambda: os.chdir(old))
    base = ["--config", "config/config.yaml", "--formulation", "85-15", "--results", "results"]
    fit = "results/calibration/85-15/fit"
    # the CLI turns identifiability warnings into log lines (a 3-cycle test cannot
    # identify every parameter)
    assert _compax(["calibrate", *base, "--out-dir", fit]) == 0
    assert _compax(["validate-calibration", *base, "--calibration", f"{fit}/result.json",
                    "--out-dir", "results/calibration/85-15/validation"]) == 0  # fmt: skip
    assert _compax(["sensitivity", *base, "--calibration", f"{fit}/result.json",
                    "--out-dir", "results/calibration/85-15/sensitivity"]) == 0  # fmt: skip
    return workdir / "results" / "calibration" / "85-15"


def test_calibrate_writes_results_with_provenance(calibrated):
    result = json.loads((calibrated / "fit" / "result.json").read_text())
    assert [t["name"] for t in result["provenance"]["tests"]] == ["m1", "cy"]
    assert result["provenance"]["inputs"]  # SHA-256 of the curve.nc files
    per_test = pd.read_csv(calibrated / "fit" / "per_test.csv", comment="#")
    assert set(per_test["test"]) == {"m1", "cy"}
    assert (per_test["r2"] > 0.9).all()
    cycles = pd.read_csv(calibrated / "fit" / "cycles.csv", comment="#")
    assert list(cycles["cycle"]) == [1, 2, 3]
    assert {"apparent_stiffness_MPa", "apparent_stiffness_MPa_model"} <= set(cycles.columns)
    params = pd.read_csv(calibrated / "fit" / "parameters.csv", comment="#")
    assert {"mu_1", "mu_e", "gamma_3", "c_over_s", "strain_offset"} <= set(params["symbol"])
    first_line = (calibrated / "fit" / "parameters.csv").read_text().splitlines()[0]
    assert first_line.startswith("# provenance:")


def test_validation_uses_only_unfitted_unloading_tests(calibrated):
    table = pd.read_csv(calibrated / "validation" / "validation.csv", comment="#")
    assert list(table["test_id"]) == ["lu"]
    assert np.isfinite(table["unloading_rmse_MPa"]).all()


def test_sensitivity_outputs(calibrated):
    sobol = pd.read_csv(calibrated / "sensitivity" / "sobol.csv", comment="#")
    assert set(sobol["output"]) == {
        "first_peak_MPa", "stabilized_peak_MPa", "cumulative_energy_MJ_m3", "residual_strain_1"
    }  # fmt: skip
    peaks = pd.read_csv(calibrated / "sensitivity" / "oat_peaks.csv", comment="#")
    assert set(peaks["cycle"]) == {1, 2, 3}


def test_report_context_and_partial(calibrated, tmp_path):
    import jinja2

    context = calibration_context(calibrated.parent.parent, tmp_path)
    assert context is not None
    (entry,) = context["formulations"]
    assert entry["name"] == "85-15"
    for figure in entry["figures"]:
        assert (tmp_path / Path(figure["src"]).name).stat().st_size > 5_000
    assert len(entry["figures"]) == 5
    assert "±" in context["parameter_table"]
    templates = REPO / "pipeline" / "report" / "templates"
    html = jinja2.Environment(loader=jinja2.FileSystemLoader(templates), autoescape=True)
    text = html.get_template("_calibration.html").render(calibration=context)
    assert "<section" in text and "figures/calibration_fit_85-15.png" in text
    assert calibration_context(tmp_path, tmp_path) is None


def test_bad_input_names_the_file(workdir, calibrated):
    base = ["--config", "config/config.yaml", "--results", "results", "--out-dir", "x"]
    with pytest.raises(InputError, match="formulation '99-99'"):
        _compax(["calibrate", "--formulation", "99-99", *base])
    with pytest.raises(
        InputError, match="cannot read a calibration result: No such file or directory"
    ):
        _compax(["validate-calibration", "--formulation", "85-15", "--calibration",
                 "missing.json", *base])  # fmt: skip


def test_parameter_table_keeps_table_6_1_order_across_formulations():
    """A formulation with fewer branches (85-00: N = 2) must not push branch 3 to the end."""
    from pipeline.report._calibration import _parameter_table

    def table(n_branches):
        groups = [("Elastic branch", "mu_1")]
        groups += [(f"Endochronic branch {j}", f"gamma_{j}") for j in range(1, n_branches + 1)]
        groups += [("Material scale function", "c"), ("Mismatch", "eps_o")]
        return pd.DataFrame(
            {
                "group": [g for g, _ in groups],
                "symbol": [s for _, s in groups],
                "value": 1.0,
                "stderr": 0.1,
            }
        )

    html = _parameter_table({"85-00": table(2), "85-15": table(3)})
    positions = [
        html.index(f"<td>{g}</td>")
        for g in (
            "Endochronic branch 2",
            "Endochronic branch 3",
            "Material scale function",
            "Mismatch",
        )
    ]
    assert positions == sorted(positions)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"fit_kinds": ["monotonic"]},
            r"config/fit\.yaml: calibration of '85-15' on m1: damage and endochronic branches "
            r"cannot be identified from monotonic tests alone; add a test that unloads \(cyclic "
            r"or loading_unloading\) to calibration\.fit_kinds, or set damage: false and "
            r"n_branches: 0, or pass --force",
        ),
        (
            {"fit_kinds": ["monotonic"], "damage": False, "n_branches": 0, "n_ogden": 200},
            r"config/fit\.yaml: calibration of '85-15' on m1: \d+ data points for 401 free "
            r"parameters; a fit needs at least 4010 \(10 per parameter\)",
        ),
    ],
)
def test_underdetermined_fit_is_refused(workdir, monkeypatch, changes, message):
    monkeypatch.chdir(workdir)
    config = yaml.safe_load((workdir / "config" / "config.yaml").read_text())
    config["calibration"].update(changes)
    (workdir / "config" / "fit.yaml").write_text(yaml.safe_dump(config))
    base = ["--config", "config/fit.yaml", "--formulation", "85-15", "--results", "results"]
    with pytest.raises(InputError, match=message):
        _compax(["calibrate", *base, "--out-dir", "refused"])
    assert not (workdir / "refused").exists()
