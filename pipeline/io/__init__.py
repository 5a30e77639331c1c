"""Readers and writers: mechanical test files, CT stacks, netCDF and provenance."""

from pipeline.io._files import cause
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
from pipeline.io.ct_stack import CTStack, open_stack
from pipeline.io.mechanical import (
    RawTest,
    read_nominal,
    read_test_file,
    to_nominal,
    write_bluehill_csv,
    write_mts_csv,
    write_tidy_csv,
)

__all__ = [
    "cause",
    "CTStack",
    "open_stack",
    "RawTest",
    "read_nominal",
    "read_test_file",
    "to_nominal",
    "write_bluehill_csv",
    "write_mts_csv",
    "write_tidy_csv",
    "atomic_directory",
    "atomic_path",
    "provenance",
    "sha256",
    "write_csv_atomic",
    "write_json_atomic",
    "write_netcdf_atomic",
    "write_text_atomic",
]
