"""Provenance records and atomic output writing.

Every output of compax records the package version, the SHA-256 of each input file and
the resolved configuration that produced it. Timestamps are deliberately left out so that
reruns are byte-identical.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

_CHUNK = 1 << 20


def sha256(path: str | Path) -> str:
    """SHA-256 hex digest of a file, read in 1 MiB chunks.

    A folder (a Zarr store) is digested as the sorted sequence of its files' relative
    paths and contents, so the digest does not depend on the order the OS lists them.
    """
    path = Path(path)
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(file.relative_to(path).as_posix().encode() + b"\0")
        with open(file, "rb") as handle:
            for block in iter(lambda h=handle: h.read(_CHUNK), b""):
                digest.update(block)
    return digest.hexdigest()


def provenance(inputs: Iterable[str | Path] = (), config: Mapping[str, Any] | None = None) -> dict:
    """Provenance record: package version, input SHA-256s and the producing config.

    Parameters
    ----------
    inputs : iterable of path
        Input files; each is hashed. Paths are recorded as given (relative paths stay
        relative so that records do not depend on the checkout location).
    config : mapping, optional
        The resolved configuration section that produced the output (must be JSON
        serialisable).
    """
    from pipeline import __version__

    return {
        "software": "compax",
        "version": __version__,
        "inputs": {str(p): sha256(p) for p in sorted(map(str, inputs))},
        "config": dict(config or {}),
    }


def provenance_json(record: Mapping[str, Any]) -> str:
    """Canonical JSON text of a provenance record (sorted keys, stable across runs)."""
    return json.dumps(record, sort_keys=True, default=_jsonable)


def _jsonable(value: Any) -> Any:
    try:
        import numpy as np

        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, np.ndarray):
            return value.tolist()
    except ImportError:  # pragma: no cover - numpy is a hard dependency
        pass
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it into place only on success.

    The temporary file lives in the destination directory so the final ``os.replace``
    is atomic. On any exception the temporary file is removed and ``path`` is left as it
    was (absent, or the previous version). A process killed outright (SIGKILL, power
    loss) leaves only its hidden ``.<name>.*.part`` temporary, which the next write of
    ``path`` removes.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates owner-only files; outputs get the usual umask-based mode
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_directory(path: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; it replaces ``path`` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(path)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _remove_stale(path: Path) -> None:
    """Remove the temporaries that a killed writer of ``path`` left (one writer per path:
    a workflow never has two jobs writing the same output)."""
    for stale in path.parent.glob(f".{glob.escape(path.name)}.*.part"):
        if stale.is_dir():
            shutil.rmtree(stale, ignore_errors=True)
        else:
            stale.unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_csv_atomic(path: str | Path, frame, record: Mapping[str, Any]) -> None:
    """Write a DataFrame as CSV with a ``# provenance: {...}`` first line, atomically.

    Read it back with ``pandas.read_csv(path, comment="#")``.
    """
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as handle:
            handle.write(f"# provenance: {provenance_json(record)}\n")
            frame.to_csv(handle, index=False, float_format="%.10g", lineterminator="\n")


def write_netcdf_atomic(path: str | Path, dataset, record: Mapping[str, Any]) -> None:
    """Write an xarray Dataset to netCDF4 with a ``provenance`` global attribute."""
    dataset = dataset.copy()
    dataset.attrs["provenance"] = provenance_json(record)
    with atomic_path(path) as tmp:
        dataset.to_netcdf(tmp, engine="netcdf4")


def write_json_atomic(path: str | Path, payload: Mapping[str, Any]) -> None:
    """Write a JSON document atomically with sorted keys and a trailing newline."""
    write_text_atomic(
        path, json.dumps(payload, sort_keys=True, indent=2, default=_jsonable) + "\n"
    )
