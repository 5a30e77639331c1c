"""Readers and writers: mechanical test files, CT stacks, netCDF and provenance."""

from pipeline.io._provenance import (
    atomic_directory,
    atomic_path,
    provenance,
    sha256,
    write_csv_atomic,
    write_json_atomic,
    write_netcdf_atomic,
    write_text_atomic,
)

__all__ = [
    "atomic_directory",
    "atomic_path",
    "provenance",
    "sha256",
    "write_csv_atomic",
    "write_json_atomic",
    "write_netcdf_atomic",
    "write_text_atomic",
]
