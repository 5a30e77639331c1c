"""Lazy stack readers: NRecon folders, multi-page and OME-TIFF, 8/16 bit, bad stacks."""

from __future__ import annotations

import numpy as np
import pytest
import tifffile

from pipeline import InputError
from pipeline.io.ct_stack import open_stack


def _nrecon(folder, volume, first=0, log=True):
    folder.mkdir(parents=True, exist_ok=True)
    for k, plane in enumerate(volume):
        tifffile.imwrite(folder / f"scan_rec{first + k:08d}.tif", plane)
    if log:
        (folder / "scan_rec.log").write_text(
            "[Reconstruction]\nPixel Size (um)=9.990000\n"
            "Minimum for CS to Image Conversion=0.000000\n"
            "Maximum for CS to Image Conversion=0.052000\n"
        )


@pytest.fixture
def volume():
    return np.random.default_rng(0).integers(0, 256, size=(12, 20, 24)).astype(np.uint8)


def test_nrecon_folder_sorted_by_index_and_dropped(tmp_path, volume):
    _nrecon(tmp_path / "s", volume, first=95)
    stack = open_stack(tmp_path / "s", drop_top=2, drop_bottom=3)
    assert stack.shape == (7, 20, 24)
    assert stack.voxel_size_um == pytest.approx(9.99)
    assert stack.contrast == (0.0, 0.052)
    assert np.array_equal(stack[0:7], volume[2:9])
    assert np.array_equal(stack[3], volume[5])
    blocks = list(stack.slabs(3, halo=1))
    assert [(z0, z1) for z0, z1, _ in blocks] == [(0, 3), (3, 6), (6, 7)]
    assert np.array_equal(blocks[1][2], volume[2 + 2 : 2 + 7])


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("ome", [False, True])
def test_multipage_and_ome(tmp_path, volume, dtype, ome):
    data = volume.astype(dtype) * (257 if dtype == np.uint16 else 1)
    path = tmp_path / ("v.ome.tif" if ome else "v.tif")
    if ome:
        tifffile.imwrite(
            path,
            data,
            ome=True,
            compression="zlib",
            metadata={"axes": "ZYX", "PhysicalSizeX": 10.0, "PhysicalSizeXUnit": "µm"},
        )
        stack = open_stack(path)
        assert stack.voxel_size_um == pytest.approx(10.0)
    else:
        tifffile.imwrite(path, data)
        stack = open_stack(path, voxel_size_um=10.0)
    assert stack.dtype == dtype and stack.shape == data.shape
    assert np.array_equal(stack[4:9], data[4:9])


def test_missing_slice_raises(tmp_path, volume):
    _nrecon(tmp_path / "s", volume)
    (tmp_path / "s" / "scan_rec00000005.tif").unlink()
    with pytest.raises(InputError, match="consecutive"):
        open_stack(tmp_path / "s")


def test_mixed_shapes_raise(tmp_path, volume):
    _nrecon(tmp_path / "s", volume)
    tifffile.imwrite(tmp_path / "s" / "scan_rec00000012.tif", np.zeros((20, 25), np.uint8))
    with pytest.raises(InputError, match="mixed stack"):
        open_stack(tmp_path / "s")


def test_mixed_dtypes_raise(tmp_path, volume):
    _nrecon(tmp_path / "s", volume)
    tifffile.imwrite(tmp_path / "s" / "scan_rec00000012.tif", np.zeros((20, 24), np.uint16))
    with pytest.raises(InputError, match="mixed stack"):
        open_stack(tmp_path / "s")


def test_float_and_missing_voxel_size_raise(tmp_path, volume):
    tifffile.imwrite(tmp_path / "f.tif", volume.astype(np.float32))
    with pytest.raises(InputError, match="8- or 16-bit"):
        open_stack(tmp_path / "f.tif", voxel_size_um=10)
    _nrecon(tmp_path / "s", volume, log=False)
    with pytest.raises(InputError, match="voxel size"):
        open_stack(tmp_path / "s")
    with pytest.raises(InputError, match="drop_top"):
        open_stack(tmp_path / "s", voxel_size_um=10, drop_top=6, drop_bottom=6)
    with pytest.raises(InputError, match="not found"):
        open_stack(tmp_path / "nothing")
