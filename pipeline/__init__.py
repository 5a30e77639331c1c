"""compax experimental data pipeline: test files, micro-CT, workflow and report."""

from importlib.metadata import PackageNotFoundError, version

from pipeline._errors import InputError

try:
    __version__ = version("compax")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["InputError", "__version__"]
