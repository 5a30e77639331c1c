"""End to end: a tiny synthetic dataset through the Snakemake workflow to the report."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]

TINY_TESTS = """\
test_id\tspecimen_id\tstate\tkind\tpath\tformat\tstrain_max\tstrain_min\tn_cycles\theight_mm
m1\t85-15-01\tvirgin\tmonotonic\tresources/demo/tests/m1.csv\tmts\t0.30\t\t\t
m2\t85-15-02\tvirgin\tmonotonic\tresources/demo/tests/m2.csv\tauto\t0.30\t\t\t
lu\t85-15-03\tvirgin\tloading_unloading\tresources/demo/tests/lu.csv\tmts\t0.16\t\t\t
cy\t85-15-05\tvirgin\tcyclic\tresources/demo/tests/cy.csv\tmts\t0.16\t0.08\t3\t
cy-aged\t85-15-05\taged\tcyclic\tresources/demo/tests/cy-aged.csv\tmts\t0.16\t0.08\t3\t26.95
"""

PLASTIC_TINY = {"particles": 6, "seed": 1, "target_density": 0.7, "loading_steps": 3,
                "unloading_steps": 2}  # fmt: skip


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, check=False)


def _snakemake(cwd: Path, *extra: str) -> subprocess.CompletedProcess:
    return _run(
        [
            sys.executable,
            "-m",
            "snakemake",
            "--snakefile",
            str(REPO / "Snakefile"),
            "--cores",
            "2",
            *extra,
        ],
        cwd,
    )


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("tiny")
    shutil.copytree(REPO / "config", root / "config")
    (root / "config" / "tests.tsv").write_text(TINY_TESTS)
    config = yaml.safe_load((root / "config" / "config.yaml").read_text())
    config["calibration"].update(  # a quick fit: this test checks wiring, not the optimum
        n_starts=2, max_nfev=150, refine_nfev=40, sensitivity={"sobol_samples": 4}
    )
    # the cheapest FE stage: this test checks its wiring, not the bias of bonded platens
    config["fe"].update(platens="frictionless", n_radial=4, n_axial=4, strain_step=0.008,
                        max_corrections=1)  # fmt: skip
    # a tiny elasto-plastic die compaction: its wiring into the report, not its Heckel fit
    config["packing"] = {"plastic": PLASTIC_TINY}
    (root / "config" / "config.yaml").write_text(yaml.safe_dump(config))
    done = _run([sys.executable, "-m", "pipeline.cli", "demo-data", "--quiet"], root)
    assert done.returncode == 0, done.stderr
    run = _snakemake(root)
    assert run.returncode == 0, run.stderr[-4000:]
    return root


def test_outputs_and_report(workdir):
    results = workdir / "results"
    cycles = pd.read_csv(results / "tests" / "cy" / "cycles.csv", comment="#")
    assert list(cycles["cycle"]) == [1, 2, 3]
    assert (cycles["peak_stress_MPa"].diff().dropna() < 0).all()  # cyclic softening
    summary = json.loads((results / "tests" / "m1" / "summary.json").read_text())
    assert summary["ultimate_strain_1"] is not None  # 85-15 has an ultimate stress (Fig. 6.3)
    truth = json.loads((workdir / "resources" / "demo" / "truth.json").read_text())
    offset = truth["tests"]["m1"]["toe_offset"]  # the synthetic mating toe
    assert 0.6 * offset < summary["toe_offset_1"] <= 1.05 * offset
    assert summary["provenance"]["inputs"]  # SHA-256 of the raw file
    levels = pd.read_csv(results / "tests" / "strain_levels.csv", comment="#")
    assert levels.loc[0, "formulation"] == "85-15"
    ageing = pd.read_csv(results / "tests" / "ageing.csv", comment="#")
    assert set(ageing["specimen_id"]) == {"85-15-05"}
    html = (results / "report" / "index.html").read_text()
    for needle in (
        "Formulation 85-15",
        "85-15-05",
        "Provenance",
        "figures/cycles_85-15-05.png",
        "Calibration of the endochronic-damage model",
        "Contact laws",
        "packing solver",
        "FE model of the specimen test",
        "frictionless platens",
        "Quantification accuracy of these numbers",  # ct-accuracy beside the profiles
        "Elasto-plastic die compaction",
        "Heckel plot of the plastic laws",
        "figures/plastic_heckel.png",
        "Heckel P_y (MPa)",  # the summary table
    ):
        assert needle in html
    plastic = pd.read_csv(results / "packing_plastic" / "summary.csv", comment="#")
    assert list(plastic["law"]) == ["hertz", "similarity", "semimechanistic"]
    assert plastic.loc[1:, "springback"].gt(0).all()
    accuracy = pd.read_csv(
        results / "ct" / "85-15-05-virgin-before" / "accuracy_phases.csv", comment="#"
    )
    assert set(accuracy["phase"]) == {"pore", "binder", "sucrose", "aluminium"}
    bias = pd.read_csv(results / "fe" / "85-15" / "bias.csv", comment="#")
    assert list(bias["cycle"]) == [1, 2, 3]
    assert (bias["peak_stress_MPa_difference_pct"].abs() < 0.5).all()  # frictionless
    correction = json.loads((results / "fe" / "85-15" / "correction.json").read_text())
    assert correction["platens"] == "frictionless" and correction["n_iterations"] >= 1
    for src in (
        "cyclic_85-15-05.png",
        "cycles_85-15-05.png",
        "monotonic_85-15.png",
        "fe_shape_85-15.png",
        "fe_fields_85-15.png",
        "fe_grid_85-15.png",
        "ct_85-15-05-virgin-before_accuracy.png",
        "plastic_pressure.png",
        "plastic_heckel.png",
        "plastic_states.png",
    ):
        assert (results / "report" / "figures" / src).stat().st_size > 10_000


def test_rerun_is_a_no_op(workdir):
    done = _run([sys.executable, "-m", "pipeline.cli", "demo-data", "--quiet"], workdir)
    assert "0 file(s) (re)written" in done.stdout
    run = _snakemake(workdir, "--dry-run")
    assert run.returncode == 0
    assert "Nothing to be done" in run.stdout + run.stderr


def test_outputs_are_reproducible(workdir, tmp_path):
    """A forced rerun gives byte-identical tables (no timestamps in tested outputs)."""
    before = {
        p: p.read_bytes()
        for p in (workdir / "results" / "tests").rglob("*")
        if p.suffix in {".csv", ".json"}
    }
    run = _snakemake(workdir, "--forceall", "results/tests/summary.csv")
    assert run.returncode == 0, run.stderr[-2000:]
    for path, content in before.items():
        assert path.read_bytes() == content, path


def test_bad_raw_file_fails_cleanly(workdir, tmp_path):
    """A truncated export: one clear line naming the file, exit 2, no partial output."""
    raw = workdir / "resources" / "demo" / "tests" / "cy.csv"
    broken = tmp_path / "cy-broken.csv"
    lines = raw.read_text().splitlines()
    broken.write_text("\n".join(lines[: 2 * len(lines) // 3]) + "\n")
    sheet = workdir / "config" / "tests.tsv"
    (tmp_path / "config").mkdir()
    for name in ("config.yaml", "specimens.tsv", "scans.tsv", "formulations.yaml"):
        shutil.copy(workdir / "config" / name, tmp_path / "config" / name)
    (tmp_path / "config" / "tests.tsv").write_text(
        sheet.read_text().replace("resources/demo/tests/cy.csv", str(broken))
    )
    out = tmp_path / "out"
    done = _run(
        [
            sys.executable,
            "-m",
            "pipeline.cli",
            "reduce-test",
            "--test",
            "cy",
            "--out-dir",
            str(out),
        ],
        tmp_path,
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert str(broken) in done.stderr and "n_cycles = 3" in done.stderr
    assert not out.exists() or not any(out.iterdir())


def test_failing_rule_shows_the_compax_line_and_the_log(workdir, tmp_path):
    """Under Snakemake a bad raw file gives the one-line compax error, its log path and no
    Python frames."""
    raw = workdir / "resources" / "demo" / "tests" / "cy.csv"
    broken = tmp_path / "cy-broken.csv"
    lines = raw.read_text().splitlines()
    broken.write_text("\n".join(lines[: 2 * len(lines) // 3]) + "\n")
    shutil.copytree(workdir / "config", tmp_path / "config")
    sheet = tmp_path / "config" / "tests.tsv"
    sheet.write_text(sheet.read_text().replace("resources/demo/tests/cy.csv", str(broken)))
    run = _snakemake(tmp_path, "results/tests/cy/summary.json")
    assert run.returncode != 0
    log = "results/logs/tests/cy.log"
    line = next(x for x in run.stderr.splitlines() if x.startswith("compax reduce-test:"))
    assert line.startswith(f"compax reduce-test: error: {broken}: test 'cy': found ")
    assert line.endswith(f"n_cycles = 3 (log: {log})")
    assert 'File "' not in run.stderr and "Traceback" not in run.stderr
    assert (tmp_path / log).read_text().strip().endswith("n_cycles = 3")
    assert not (tmp_path / "results" / "tests" / "cy" / "summary.json").exists()


def test_snakemake_report(workdir):
    """Outputs are marked with report(...): Snakemake's own report builds (zip form)."""
    run = _snakemake(workdir, "--report", "report.zip")
    assert run.returncode == 0, run.stderr[-2000:]
    import zipfile

    with zipfile.ZipFile(workdir / "report.zip") as archive:
        names = archive.namelist()
    assert any(n.endswith("cycles.csv") for n in names)
    assert sum(n.endswith("/cycles.csv") for n in names) == 2  # cy and cy-aged
    assert any(n.endswith("/bias.csv") for n in names)  # the FE stage
    assert any(n.endswith("/index.html") and "/raw/" in n for n in names)  # comparison report


def _visible(results: Path) -> list[Path]:
    """Output files under ``results`` (not logs, not hidden temporaries)."""
    return [
        p for p in results.rglob("*")
        if p.is_file() and "logs" not in p.relative_to(results).parts
        and not any(part.startswith(".") for part in p.relative_to(results).parts)
    ]  # fmt: skip


def _kill_during(root: Path, reference: Path, target: str, log: str) -> None:
    """Run Snakemake for ``target`` and SIGKILL it (and its jobs) while the job writing
    ``log`` runs; meanwhile every visible table must be the complete one.

    The kill comes a delay after the job started; if the job was done by then, its outputs
    are removed and it is tried again with a shorter delay.
    """
    command = [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
               "--cores", "2", target]  # fmt: skip
    for delay in (2.0, 1.0, 0.5, 0.25, 0.1):
        _run([*command[:4], "--unlock"], root)
        (root / log).unlink(missing_ok=True)
        proc = subprocess.Popen(
            command, cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True,
        )  # fmt: skip
        started, deadline = None, time.monotonic() + 900
        try:
            while proc.poll() is None and time.monotonic() < deadline:
                for path in _visible(root / "results"):
                    if path.suffix in {".csv", ".json"}:
                        expected = reference / path.relative_to(root)
                        assert path.read_bytes() == expected.read_bytes(), f"partial {path}"
                if started is None and (root / log).exists():
                    started = time.monotonic()
                if started is not None and time.monotonic() - started > delay:
                    break
                time.sleep(0.05)
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        assert started is not None, f"{log} never appeared"
        if not (root / target).exists():
            return  # killed in the middle of the job
        shutil.rmtree((root / target).parent)
    raise AssertionError(f"the job of {target} always ended within 0.1 s")


def test_sigkill_mid_calibration_and_mid_segmentation(workdir, tmp_path):
    """Killed outright in the middle of a calibration and of a ct-segment, the workflow
    leaves no partial output visible, and its rerun writes byte-identical outputs."""
    root = tmp_path / "crash"
    for folder in ("config", "resources"):
        shutil.copytree(workdir / folder, root / folder)
    fit = "results/calibration/85-15/fit/result.json"
    scan = "results/ct/85-15-05-virgin-before/segmentation.json"
    _kill_during(root, workdir, fit, "results/logs/calibration/85-15-fit.log")
    _kill_during(root, workdir, scan, "results/logs/ct/85-15-05-virgin-before_segment.log")

    assert _run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
                 "--unlock"], root).returncode == 0  # fmt: skip
    run = _snakemake(root, "--rerun-incomplete", fit, scan)
    assert run.returncode == 0, run.stderr[-3000:]
    outputs = [p for p in _visible(root / "results") if p.suffix in {".csv", ".json"}]
    for folder in ("calibration/85-15/fit", "ct/85-15-05-virgin-before"):
        assert any(str(p).startswith(str(root / "results" / folder)) for p in outputs)
    for path in outputs:
        assert path.read_bytes() == (workdir / path.relative_to(root)).read_bytes(), path
    assert not [p for p in (root / "results").rglob("*.part")]
