"""Writers of micro-CT label volumes (DESIGN.md: 0 outside, 1 pore … 4 aluminium).

Two formats, chosen by the path's suffix:

* ``.zarr`` — a Zarr v3 array, chunks of 32 slices × 512 × 512, Blosc-zstd (level 1)
  with bit shuffling. Labels use 3 bits of every byte, so this compresses about 8× at
  ~1 GB/s and releases the GIL; every chunk is written independently, so
  ``dask.distributed`` workers write their own slices. Read it with
  ``zarr.open_array(path)``, ``dask.array.from_zarr(path)`` or napari; the provenance
  is the array attribute ``provenance``.
* ``.tif`` / ``.tiff`` — a tiled, zlib-compressed BigTIFF, one page per slice (ImageJ,
  CT-Analyser), provenance in the ImageDescription of the first page. Slower to write
  (~40 Mvox/s).
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import numpy as np

LABEL_CHUNKS = (32, 512, 512)


def is_zarr(path) -> bool:
    """A ``.zarr`` path, or an existing folder (the temporary folder of an atomic write)."""
    return Path(path).suffix.lower() == ".zarr" or Path(path).is_dir()


class ZarrLabelWriter:
    """Writes label slabs into a Zarr array; picklable (reopens the array by path)."""

    def __init__(self, path, shape, description: str | None = None):
        import zarr
        from zarr.codecs import BloscCodec

        self.path = str(path)
        chunks = tuple(min(c, s) for c, s in zip(LABEL_CHUNKS, shape, strict=True))
        array = zarr.create_array(
            store=self.path,
            shape=tuple(int(s) for s in shape),
            chunks=chunks,
            dtype="uint8",
            compressors=BloscCodec(cname="zstd", clevel=1, shuffle="bitshuffle"),
            fill_value=0,
            overwrite=True,
        )
        array.attrs.update(
            {
                "labels": {
                    "0": "outside",
                    "1": "pore",
                    "2": "binder",
                    "3": "sucrose",
                    "4": "aluminium",
                },
                "provenance": description or "",
            }
        )
        self._array = None

    def __getstate__(self):
        return {"path": self.path, "_array": None}

    def write(self, z0: int, labels: np.ndarray) -> None:
        if self._array is None:
            import zarr

            self._array = zarr.open_array(self.path, mode="r+")
        # One row of chunks at a time: zarr encodes a call's chunks concurrently, and a
        # whole 32-slice slab of a full scan would hold ~0.5 GB of buffers at once.
        step = self._array.chunks[1]
        for y0 in range(0, labels.shape[1], step):
            self._array[z0 : z0 + labels.shape[0], y0 : y0 + step] = labels[:, y0 : y0 + step]

    def close(self) -> None:
        self._array = None


class TiffLabelWriter:
    """Writes label slabs as pages of a tiled BigTIFF (in order)."""

    def __init__(self, path, shape, description: str | None = None):
        import tifffile

        self.shape = tuple(int(s) for s in shape)
        self.description = description
        self._tif = tifffile.TiffWriter(path, bigtiff=True)
        self._next = 0

    def __getstate__(self):
        raise TypeError("TIFF labels are written in order by one process; use a .zarr path")

    def write(self, z0: int, labels: np.ndarray) -> None:
        if z0 != self._next:
            raise ValueError(f"TIFF labels must be written in order: got slice {z0}")
        ny, nx = self.shape[1:]
        for k, plane in enumerate(labels):
            self._tif.write(
                plane,
                compression="zlib",
                compressionargs={"level": 1},
                tile=(256, 256) if min(ny, nx) >= 256 else None,
                description=self.description if z0 + k == 0 else None,
                metadata=None,
                maxworkers=2,
                contiguous=False,
            )
        self._next = z0 + labels.shape[0]

    def close(self) -> None:
        self._tif.close()


@contextmanager
def label_writer(path, shape, description: str | None = None):
    """Context manager yielding a writer for ``path`` (``None``: no writer)."""
    if path is None:
        yield None
        return
    writer = (ZarrLabelWriter if is_zarr(path) else TiffLabelWriter)(path, shape, description)
    try:
        yield writer
    finally:
        writer.close()
