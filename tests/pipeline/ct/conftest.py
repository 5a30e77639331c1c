"""Small phantoms shared by the micro-CT tests (built once per session)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.synthetic.phantom import PhantomSpec, phantom_labels, write_phantom

SMALL = PhantomSpec(shape=(32, 112, 112), diameter_mm=0.95, sucrose_size_um=(60.0, 150.0))


@pytest.fixture(scope="session")
def small_labels() -> np.ndarray:
    return phantom_labels(SMALL)


@pytest.fixture(scope="session")
def small_scan(tmp_path_factory, small_labels):
    """An NRecon-style folder of the small phantom and its truth."""
    root = tmp_path_factory.mktemp("scan")
    return write_phantom(root / "A", SMALL, name="A", labels=small_labels, noise_seed=1)


@pytest.fixture(scope="session")
def small_spec() -> PhantomSpec:
    return SMALL
