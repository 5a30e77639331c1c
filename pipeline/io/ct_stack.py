"""Lazy, slab-by-slab readers of reconstructed micro-CT stacks.

Supported inputs (8- or 16-bit):

* a folder of NRecon slices ``*_rec<index>.tif`` (sorted by the trailing index, which
  must be consecutive), with the NRecon ``*_rec.log`` for the pixel size and the
  contrast window ("Minimum/Maximum for CS to Image Conversion");
* a multi-page TIFF or an OME-TIFF (voxel size from the OME ``PhysicalSizeX``).

Nothing is read until a slab is requested; an uncompressed contiguous TIFF is read slab
by slab straight from the file at its data offset (no memory map stays resident).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tifffile

from pipeline._errors import InputError

_SLICE_PATTERN = re.compile(r"_rec(\d+)\.tiff?$", re.IGNORECASE)
_LOG_PIXEL = re.compile(r"^\s*(?:Image )?Pixel Size \(um\)\s*=\s*([0-9.eE+-]+)", re.MULTILINE)
_LOG_MIN = re.compile(r"^\s*Minimum for CS to Image Conversion\s*=\s*([0-9.eE+-]+)", re.MULTILINE)
_LOG_MAX = re.compile(r"^\s*Maximum for CS to Image Conversion\s*=\s*([0-9.eE+-]+)", re.MULTILINE)
_SUPPORTED = (np.dtype(np.uint8), np.dtype(np.uint16))


@dataclass(frozen=True)
class CTStack:
    """A reconstructed stack read lazily slab by slab.

    Index it like an array along the slice axis (``stack[z0:z1]`` returns a
    ``(z1 − z0, Y, X)`` ndarray); only those slices are read.

    Attributes
    ----------
    path : Path
        The folder or file.
    shape : (int, int, int)
        (slices, rows, columns) after dropping the edge slices.
    dtype : numpy.dtype
        uint8 or uint16.
    voxel_size_um : float
    contrast : (float, float) or None
        Attenuation values mapped to the gray range, as recorded by NRecon.
    first_slice : int
        Index of the first kept slice in the original stack.
    """

    path: Path
    shape: tuple[int, int, int]
    dtype: np.dtype
    voxel_size_um: float
    contrast: tuple[float, float] | None = None
    first_slice: int = 0
    _files: tuple[Path, ...] = field(default=(), repr=False)
    _series_file: Path | None = field(default=None, repr=False)
    _data_offset: int | None = field(default=None, repr=False)
    _zarr: bool = field(default=False, repr=False)

    @property
    def ndim(self) -> int:
        return 3

    @property
    def voxel_size_mm(self) -> float:
        return self.voxel_size_um * 1e-3

    @property
    def n_voxels(self) -> int:
        return int(np.prod(self.shape))

    @property
    def source_files(self) -> tuple[Path, ...]:
        """The files the stack is read from, for provenance: every slice file of a folder
        (the dropped edge slices too), or the one TIFF file or Zarr folder."""
        return self._files if self._files else (self._series_file,)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key) -> np.ndarray:
        if isinstance(key, (int, np.integer)):
            return self._read(int(key), int(key) + 1)[0]
        if isinstance(key, slice):
            start, stop, step = key.indices(self.shape[0])
            if step != 1:
                raise InputError(f"{self.path}: slabs must be contiguous (step 1)")
            return self._read(start, max(start, stop))
        if isinstance(key, tuple) and key and isinstance(key[0], slice):
            return self[key[0]][(slice(None), *key[1:])]
        raise TypeError("CTStack supports stack[z] and stack[z0:z1]")

    def read_into(self, z0: int, z1: int, out: np.ndarray) -> np.ndarray:
        """Read slices z0 … z1 − 1 into ``out`` (C-contiguous, this stack's dtype).

        Reusing one buffer for every slab avoids the page faults of a fresh allocation,
        which on virtual machines cost as much as the read itself (~0.5 GB/s).
        """
        if out.shape != (z1 - z0, *self.shape[1:]) or out.dtype != self.dtype:
            raise ValueError(f"read_into: expected a {(z1 - z0, *self.shape[1:])} buffer")
        return self._read(z0, z1, out)

    def _read(self, z0: int, z1: int, out: np.ndarray | None = None) -> np.ndarray:
        if out is None:
            out = np.empty((z1 - z0, *self.shape[1:]), dtype=self.dtype)
        g0 = self.first_slice + z0
        if self._files:
            for k, path in enumerate(self._files[g0 : g0 + (z1 - z0)]):
                plane = _read_plane(path)
                if plane.shape != self.shape[1:] or plane.dtype != self.dtype:
                    raise InputError(
                        f"slice shape/dtype {plane.shape} {plane.dtype}: expected "
                        f"{self.shape[1:]} {self.dtype} like the first slice",
                        path,
                    )
                out[k] = plane
            return out
        n = z1 - z0
        if self._data_offset is not None:
            # Uncompressed contiguous data: read the slab straight from the file (no mmap,
            # so nothing of the file stays resident).
            plane = int(np.prod(self.shape[1:]))
            with open(self._series_file, "rb") as handle:
                handle.seek(self._data_offset + g0 * plane * self.dtype.itemsize)
                got = handle.readinto(memoryview(out.reshape(-1).view(np.uint8)))
            if got != out.nbytes:
                raise InputError(
                    f"slices {g0}-{g0 + n - 1}: the file ends early (truncated stack)",
                    self._series_file,
                )
            return out
        if self._zarr:
            import zarr

            return np.asarray(zarr.open_array(str(self._series_file), mode="r")[g0 : g0 + n])
        with tifffile.TiffFile(self._series_file) as tif:
            pages = tif.series[0].pages
            for k in range(n):
                out[k] = pages[g0 + k].asarray()
        return out

    def slabs(self, size: int, halo: int = 0) -> Iterator[tuple[int, int, np.ndarray]]:
        """Iterate over slabs of ``size`` slices, each padded by up to ``halo`` slices.

        Yields
        ------
        z0, z1 : int
            The slab's own slices (without halo).
        block : ndarray
            Slices ``max(z0 − halo, 0) … min(z1 + halo, Z)``.
        """
        nz = self.shape[0]
        for z0 in range(0, nz, size):
            z1 = min(z0 + size, nz)
            yield z0, z1, self[max(z0 - halo, 0) : min(z1 + halo, nz)]

    def record(self) -> dict:
        """Metadata for provenance records."""
        return {
            "path": str(self.path),
            "shape": list(self.shape),
            "dtype": str(self.dtype),
            "voxel_size_um": self.voxel_size_um,
            "contrast": None if self.contrast is None else list(self.contrast),
            "first_slice": self.first_slice,
        }


def _read_plane(path: Path) -> np.ndarray:
    try:
        return tifffile.imread(path)
    except (OSError, ValueError, tifffile.TiffFileError) as error:
        raise InputError(f"cannot read slice: {error}", path) from None


def _nrecon_log(folder: Path) -> tuple[float | None, tuple[float, float] | None]:
    """Pixel size (µm) and contrast window from an NRecon ``*_rec.log`` in ``folder``."""
    for log in sorted(folder.glob("*.log")):
        text = log.read_text(encoding="utf-8", errors="replace")
        pixel = _LOG_PIXEL.search(text)
        if pixel is None:
            continue
        lo, hi = _LOG_MIN.search(text), _LOG_MAX.search(text)
        contrast = (float(lo.group(1)), float(hi.group(1))) if lo and hi else None
        return float(pixel.group(1)), contrast
    return None, None


def _ome_voxel_size(tif: tifffile.TiffFile) -> float | None:
    if not tif.is_ome or not tif.ome_metadata:
        return None
    try:
        root = ET.fromstring(tif.ome_metadata)
    except ET.ParseError:
        return None
    for element in root.iter():
        if element.tag.endswith("Pixels") and "PhysicalSizeX" in element.attrib:
            size = float(element.attrib["PhysicalSizeX"])
            unit = element.attrib.get("PhysicalSizeXUnit", "µm")
            factor = {"µm": 1.0, "um": 1.0, "nm": 1e-3, "mm": 1e3}.get(unit)
            return None if factor is None else size * factor
    return None


def _check_dtype(dtype: np.dtype, path: Path) -> np.dtype:
    dtype = np.dtype(dtype)
    if dtype not in _SUPPORTED:
        raise InputError(f"pixel type {dtype}: expected 8- or 16-bit unsigned slices", path)
    return dtype


def open_stack(
    path: str | Path,
    *,
    voxel_size_um: float | None = None,
    drop_top: int = 0,
    drop_bottom: int = 0,
) -> CTStack:
    """Open a reconstructed stack lazily.

    Parameters
    ----------
    path : str or Path
        A folder of NRecon slices, a multi-page TIFF, an OME-TIFF or a 3D Zarr array
        (``.zarr`` folder, e.g. labels written by :func:`pipeline.ct.segment_scan`).
    voxel_size_um : float, optional
        Voxel size; overrides (and is required without) the metadata.
    drop_top, drop_bottom : int
        Edge slices to discard at the start and the end of the slice order (the thesis
        drops 68 and 70 low-quality cone-beam slices, Ch. 4.5).

    Raises
    ------
    pipeline.InputError
        Missing or non-consecutive slices, mixed shapes or dtypes, an unsupported pixel
        type, no voxel size, or nothing left after dropping the edge slices.
    """
    path = Path(path)
    if not path.exists():
        raise InputError("CT stack not found: expected a slice folder or a TIFF file", path)
    if path.is_dir() and path.suffix.lower() == ".zarr":
        stack = _open_zarr(path, voxel_size_um)
    elif path.is_dir():
        stack = _open_folder(path, voxel_size_um)
    else:
        stack = _open_file(path, voxel_size_um)
    if drop_top < 0 or drop_bottom < 0:
        raise InputError("drop_top/drop_bottom: expected non-negative slice counts", path)
    nz = stack.shape[0] - drop_top - drop_bottom
    if nz < 1:
        raise InputError(
            f"{stack.shape[0]} slices: expected more than drop_top + drop_bottom = "
            f"{drop_top + drop_bottom}",
            path,
        )
    return CTStack(
        path=stack.path,
        shape=(nz, *stack.shape[1:]),
        dtype=stack.dtype,
        voxel_size_um=stack.voxel_size_um,
        contrast=stack.contrast,
        first_slice=drop_top,
        _files=stack._files,
        _series_file=stack._series_file,
        _data_offset=stack._data_offset,
        _zarr=stack._zarr,
    )


def _resolve_voxel_size(metadata: float | None, override: float | None, path: Path) -> float:
    size = override if override is not None else metadata
    if size is None or not np.isfinite(size) or size <= 0:
        raise InputError(
            "voxel size: expected it in the metadata (NRecon log, OME PhysicalSizeX) or "
            "as voxel_size_um in the scans sheet/config",
            path,
        )
    return float(size)


def _open_folder(folder: Path, voxel_size_um: float | None) -> CTStack:
    indexed = []
    for candidate in folder.iterdir():
        match = _SLICE_PATTERN.search(candidate.name)
        if match:
            indexed.append((int(match.group(1)), candidate))
    if not indexed:
        raise InputError("no NRecon slices: expected files named *_rec<index>.tif", folder)
    indexed.sort()
    indices = np.array([i for i, _ in indexed])
    gaps = np.flatnonzero(np.diff(indices) != 1)
    if gaps.size:
        first = gaps[0]
        raise InputError(
            f"slice index {indices[first]} is followed by {indices[first + 1]}: expected "
            f"consecutive slice indices (missing or duplicated slices)",
            folder,
        )
    files = tuple(p for _, p in indexed)
    # Check every header (cheap) so that mixed stacks fail before any processing.
    shape = dtype = None
    for p in files:
        try:
            with tifffile.TiffFile(p) as tif:
                page = tif.pages[0]
                this_shape, this_dtype = tuple(page.shape), np.dtype(page.dtype)
        except (OSError, ValueError, tifffile.TiffFileError) as error:
            raise InputError(f"cannot read slice: {error}", p) from None
        if len(this_shape) != 2:
            raise InputError(f"slice shape {this_shape}: expected a 2-D gray-scale slice", p)
        if shape is None:
            shape, dtype = this_shape, _check_dtype(this_dtype, p)
        elif this_shape != shape or this_dtype != dtype:
            raise InputError(
                f"slice shape/dtype {this_shape} {this_dtype}: expected {shape} {dtype} like "
                f"{files[0].name} (mixed stack)",
                p,
            )
    metadata_size, contrast = _nrecon_log(folder)
    return CTStack(
        path=folder,
        shape=(len(files), *shape),
        dtype=dtype,
        voxel_size_um=_resolve_voxel_size(metadata_size, voxel_size_um, folder),
        contrast=contrast,
        _files=files,
    )


def _open_file(path: Path, voxel_size_um: float | None) -> CTStack:
    try:
        with tifffile.TiffFile(path) as tif:
            series = tif.series[0]
            shape = tuple(series.shape)
            dtype = np.dtype(series.dtype)
            metadata_size = _ome_voxel_size(tif)
            offset = series.dataoffset
            byteorder_ok = tif.byteorder == "<" or np.dtype(series.dtype).itemsize == 1
            page_shapes = {tuple(p.shape) for p in series.pages}
            page_dtypes = {np.dtype(p.dtype) for p in series.pages}
            if len(tif.series) > 1 and not tif.is_ome:
                extra = [tuple(s.shape) for s in tif.series[1:]]
                raise InputError(
                    f"pages of different shapes {shape} and {extra}: expected one stack of "
                    "equal slices",
                    path,
                )
    except InputError:
        raise
    except (OSError, ValueError, tifffile.TiffFileError) as error:
        raise InputError(f"cannot read TIFF: {error}", path) from None
    if len(page_shapes) > 1 or len(page_dtypes) > 1:
        raise InputError("mixed page shapes or dtypes: expected one stack of equal slices", path)
    shape = tuple(s for s in shape if s != 1) if len(shape) > 3 else shape
    if len(shape) == 2:
        shape = (1, *shape)
    if len(shape) != 3:
        raise InputError(f"TIFF series shape {shape}: expected (slices, rows, columns)", path)
    return CTStack(
        path=path,
        shape=shape,
        dtype=_check_dtype(dtype, path),
        voxel_size_um=_resolve_voxel_size(metadata_size, voxel_size_um, path),
        _series_file=path,
        _data_offset=int(offset) if offset is not None and byteorder_ok else None,
    )


def _open_zarr(path: Path, voxel_size_um: float | None) -> CTStack:
    import zarr

    try:
        array = zarr.open_array(str(path), mode="r")
    except Exception as error:  # zarr raises several types for a broken store
        raise InputError(f"not a readable Zarr array ({error})", path) from None
    if array.ndim != 3:
        raise InputError(f"expected a 3D (slices, rows, columns) array, got {array.shape}", path)
    dtype = _check_dtype(np.dtype(array.dtype), path)
    metadata = array.attrs.get("voxel_size_um")
    return CTStack(
        path=path,
        shape=tuple(int(s) for s in array.shape),
        dtype=dtype,
        voxel_size_um=_resolve_voxel_size(metadata, voxel_size_um, path),
        _series_file=path,
        _zarr=True,
    )
