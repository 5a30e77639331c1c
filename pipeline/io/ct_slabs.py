"""Double-buffered slab reader of a CT stack: the next slab is read while one is processed.

The streamed CT passes (:mod:`pipeline.ct`) read a stack chunk by chunk, so memory does not
grow with the stack (DESIGN.md, "Scale").
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np


class SlabReader:
    """Reads slabs of a stack into two reused buffers, the next slab in the background.

    ``read(z0, z1, ahead=(n0, n1))`` returns slices z0 … z1 − 1 and starts reading
    n0 … n1 − 1 into the other buffer on a thread (file reads release the GIL), so that
    the read, which needs one core, overlaps the parallel kernels of the CT passes. The
    returned slab stays valid until the next ``read``. The buffers are reused because
    fresh large allocations fault every page.

    Parameters
    ----------
    stack : CTStack or (Z, Y, X) uint8/uint16 array-like
        Read with :meth:`CTStack.read_into` when it has one (and only then ahead), else
        by slicing.
    max_slices : int
        Largest slab that will be requested.
    dtype : numpy.dtype
        The stack's gray-value type.
    """

    def __init__(self, stack, max_slices: int, dtype):
        self.stack = stack
        self.shape = (int(max_slices), *(int(s) for s in stack.shape[1:]))
        self.dtype = np.dtype(dtype)
        self._buffers: list = [None, None]
        self._current = 1
        self._pending = None  # ((n0, n1), future, buffer index)
        self._pool = None

    def _slab(self, index: int, z0: int, z1: int) -> np.ndarray:
        if self._buffers[index] is None:
            self._buffers[index] = np.empty(self.shape, dtype=self.dtype)
        return self._buffers[index][: z1 - z0]

    def _fill(self, out: np.ndarray, z0: int, z1: int) -> np.ndarray:
        if hasattr(self.stack, "read_into"):
            return self.stack.read_into(z0, z1, out)
        out[:] = np.asarray(self.stack[z0:z1])
        return out

    def read(self, z0: int, z1: int, ahead: tuple[int, int] | None = None) -> np.ndarray:
        slab = None
        if self._pending is not None:
            wanted, future, index = self._pending
            self._pending = None
            future.result()  # also when unwanted: its buffer is about to be reused
            if wanted == (z0, z1):
                slab, self._current = self._slab(index, z0, z1), index
        if slab is None:
            self._current = 1 - self._current
            slab = self._fill(self._slab(self._current, z0, z1), z0, z1)
        if ahead is not None and ahead[1] > ahead[0] and hasattr(self.stack, "read_into"):
            if self._pool is None:
                self._pool = ThreadPoolExecutor(1)
            index = 1 - self._current
            out = self._slab(index, *ahead)
            self._pending = (tuple(ahead), self._pool.submit(self._fill, out, *ahead), index)
        return slab

    def close(self) -> None:
        if self._pending is not None:
            self._pending[1].result()
            self._pending = None
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
