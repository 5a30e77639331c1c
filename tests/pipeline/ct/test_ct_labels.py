"""Label writers: every chunk the direct zarr encoder writes reads back through zarr."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import zarr

from pipeline.io.ct_labels import ZarrLabelWriter, chunk_shape, label_writer


@pytest.mark.parametrize(
    ("shape", "expected"),
    [
        ((954, 2570, 2570), (32, 514, 514)),
        ((10, 100, 700), (10, 100, 700)),
        ((40, 1100, 1500), (32, 550, 500)),
    ],
)
def test_chunk_shape_splits_slices_into_equal_tiles(shape, expected):
    assert chunk_shape(shape) == expected


def test_direct_chunks_read_back_through_zarr(tmp_path):
    # 70 slices: two full z chunks and a partial one; 1100 × 1030: edge tiles padded.
    shape = (70, 1100, 1030)
    labels = np.random.default_rng(3).integers(0, 5, size=shape, dtype=np.uint8)
    with label_writer(tmp_path / "l.zarr", shape, "provenance text") as writer:
        for z0 in range(0, shape[0], 32):
            writer.write(z0, labels[z0 : z0 + 32])
    stored = zarr.open_array(str(tmp_path / "l.zarr"), mode="r")
    assert stored.chunks == (32, 550, 515)
    assert np.array_equal(stored[:], labels)
    assert stored.attrs["provenance"] == "provenance text"


def test_unaligned_slabs_fall_back_to_zarr_and_writer_pickles(tmp_path):
    shape = (40, 64, 48)
    labels = np.random.default_rng(4).integers(0, 5, size=shape, dtype=np.uint8)
    writer = ZarrLabelWriter(tmp_path / "l.zarr", shape)
    writer.write(0, labels[:5])  # not a whole chunk: zarr's own setitem
    clone = pickle.loads(pickle.dumps(writer))  # as sent to a dask worker
    clone.write(5, labels[5:32])
    clone.write(32, labels[32:])  # the last, partial z chunk: direct
    clone.close()
    writer.close()
    assert np.array_equal(zarr.open_array(str(tmp_path / "l.zarr"))[:], labels)
