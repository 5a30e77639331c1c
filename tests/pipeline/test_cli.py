"""The command line: bad input is one line naming the file, exit code 2, no partial output."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline.cli import main

REPO = Path(__file__).resolve().parents[2]
HEADER = "test_id\tspecimen_id\tstate\tkind\tpath\tformat\tstrain_max\tstrain_min\tn_cycles\n"
GOOD = '"Time","Crosshead","Force"\n"sec","mm","kN"\n' + "".join(
    f'"{0.1 * i:.1f}","{-0.002 * i:.4f}","{-0.0005 * i:.5f}"\n' for i in range(60)
)


@pytest.fixture()
def project(tmp_path, monkeypatch):
    shutil.copytree(REPO / "config", tmp_path / "config")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _sheet(project: Path, text: str, kind: str = "monotonic") -> Path:
    raw = project / "raw.csv"
    raw.write_text(text)
    row = f"t1\t85-15-01\tvirgin\t{kind}\traw.csv\tauto\t0.1\t0.05\t5\n"
    (project / "config" / "tests.tsv").write_text(HEADER + row)
    return raw


BAD_FILES = {
    "empty file": ("", "empty"),
    "missing column": (GOOD.replace('"Force"', '"Temperature"'), "Force"),
    "NaN": (GOOD.replace('"-0.00100"', '"nan"', 1), "line"),
    "non-monotonic time": (GOOD.replace('"0.5","', '"0.3","', 1), "time"),
    "unknown units": (GOOD.replace('"kN"', '"furlong"'), "furlong"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_raw_file(project, capsys, case):
    text, needle = BAD_FILES[case]
    raw = _sheet(project, text)
    code = main(["reduce-test", "--test", "t1", "--out-dir", "out"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(raw.name) in err and needle.lower() in err.lower()
    assert not (project / "out").exists() or not any((project / "out").iterdir())
    assert raw.read_text() == text  # raw inputs are never written


def test_fewer_cycles_than_declared(project, capsys):
    raw = _sheet(project, GOOD, kind="cyclic")
    assert main(["reduce-test", "--test", "t1", "--out-dir", "out"]) == 2
    err = capsys.readouterr().err
    assert str(raw.name) in err and "cycle" in err


def test_unknown_test(project, capsys):
    _sheet(project, GOOD)
    assert main(["reduce-test", "--test", "nope", "--out-dir", "out"]) == 2
    assert "tests.tsv: unknown test 'nope'" in capsys.readouterr().err


def test_good_file_writes_outputs_with_provenance(project, capsys):
    import json

    from pipeline.io import sha256

    raw = _sheet(project, GOOD)
    assert main(["reduce-test", "--test", "t1", "--out-dir", "out"]) == 0
    summary = json.loads((project / "out" / "summary.json").read_text())
    assert summary["provenance"]["inputs"] == {"raw.csv": sha256(raw)}
    assert summary["provenance"]["config"]["test"]["test_id"] == "t1"
    assert (project / "out" / "curve.nc").exists()
    assert not list((project / "out").glob("*.part"))
