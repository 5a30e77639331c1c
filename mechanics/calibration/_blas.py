"""Keep OpenBLAS single-threaded during small least-squares problems.

The trust-region steps factor tall, thin Jacobians (a few thousand rows, ~20 columns).
For such sizes a multi-threaded OpenBLAS is ~10x *slower* than one thread when the cores
are busy (here: the other calibration worker), so the fit runs with one BLAS thread per
process. Works on the OpenBLAS builds bundled with numpy and scipy (found through
``/proc/self/maps``); elsewhere it does nothing.
"""

from __future__ import annotations

import ctypes
import re
from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache

_PREFIXES = ("scipy_openblas", "openblas")
_SUFFIXES = ("64_", "")


@cache
def _controls() -> tuple[tuple[object, object], ...]:
    try:
        with open("/proc/self/maps", encoding="utf-8") as handle:
            maps = handle.read()
    except OSError:
        return ()
    controls = []
    for path in sorted(set(re.findall(r"(/\S*openblas\S*\.so\S*)", maps))):
        try:
            library = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in _PREFIXES:
            for suffix in _SUFFIXES:
                setter = getattr(library, f"{prefix}_set_num_threads{suffix}", None)
                getter = getattr(library, f"{prefix}_get_num_threads{suffix}", None)
                if setter is not None and getter is not None:
                    getter.restype = ctypes.c_int
                    controls.append((setter, getter))
                    break
            else:
                continue
            break
    return tuple(controls)


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block with one OpenBLAS thread; restore the previous count afterwards."""
    import scipy.linalg  # noqa: F401  (load scipy's own OpenBLAS before looking it up)

    controls = _controls()
    previous = [getter() for _, getter in controls]
    for setter, _ in controls:
        setter(1)
    try:
        yield
    finally:
        for (setter, _), count in zip(controls, previous, strict=True):
            setter(count)
