"""Specimen mask edge: the partial-volume area, the level that matches it, the envelope."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from pipeline.ct import air_threshold, score_phantom, slice_mask
from pipeline.ct._mask import level_mask, partial_volume_area
from pipeline.synthetic.phantom import PhantomSpec

AIR, MATERIAL = 8.0, 150.0


def _blurred_disc(radius: float, sigma: float, n: int = 96, noise: float = 0.0, seed: int = 0):
    """(Y, X) float32 slice of a uniform disc, supersampled 4 × for its exact area."""
    f = 4
    c = (n * f - 1) / 2
    y, x = np.mgrid[: n * f, : n * f]
    fine = np.where(np.hypot(y - c, x - c) <= radius * f, MATERIAL, AIR)
    plane = fine.reshape(n, f, n, f).mean(axis=(1, 3))
    plane = ndimage.gaussian_filter(plane, sigma)
    plane += np.random.default_rng(seed).normal(0.0, noise, plane.shape)
    return plane.astype(np.float32), np.pi * radius**2


@pytest.mark.parametrize("radius", [20.0, 30.5])
@pytest.mark.parametrize("sigma", [0.5, 1.0])
def test_partial_volume_area_of_a_blurred_disc(radius, sigma):
    plane, area = _blurred_disc(radius, sigma)
    a_pv, g_a, g_s = partial_volume_area(plane, 0.5 * (AIR + MATERIAL) - 30.0)
    assert g_a == pytest.approx(AIR, abs=0.05)
    assert g_s == pytest.approx(MATERIAL, abs=0.05)
    assert a_pv == pytest.approx(area, rel=2e-3)


@pytest.mark.parametrize("sigma", [0.5, 1.0])
def test_edge_level_of_a_uniform_step_is_its_half_maximum(sigma):
    # A symmetric blur crosses half the step height at the true edge, so on a uniform
    # specimen the level with the partial-volume area is the half maximum (up to the
    # small shift of a curved edge and the pixel sampling).
    planes = np.stack([_blurred_disc(30.5, sigma, noise=3.0, seed=s)[0] for s in range(3)])
    level = air_threshold(planes)
    assert level == pytest.approx(0.5 * (AIR + MATERIAL), abs=4.0)
    area = np.mean([level_mask(p, level).sum() for p in planes])
    assert area == pytest.approx(np.pi * 30.5**2, rel=3e-3)
    # The envelope is the pixels whose centres lie inside the edge, as a phantom's truth.
    yc, xc = np.mgrid[:96, :96] - 95 / 2
    centres = int((np.hypot(yc, xc) < 30.5).sum())
    assert np.mean([slice_mask(p, level).sum() for p in planes]) == pytest.approx(
        centres, rel=2e-3
    )


def _pitted_disc(radius: float, seed: int, n: int = 200, noise: float = 5.0):
    """(Y, X) float32 slice of a two-phase disc with air-gray pores open to its surface.

    Sucrose-gray patches in binder, and pores of 2-4 pixels radius centred just inside
    the surface, about a tenth of its circumference; supersampled 4 x, blurred, noisy.
    Returns the slice and the pixel centres inside the envelope (the disc, pores included).
    """
    rng = np.random.default_rng(seed)
    f = 4
    c = (n * f - 1) / 2
    y, x = (np.mgrid[: n * f, : n * f] - c) / f
    r = np.hypot(y, x)
    gray = np.where(np.sin(0.31 * x + 2 * seed) * np.sin(0.23 * y) > -0.2, 150.0, 70.0)
    fine = np.where(r <= radius, gray, AIR)
    for theta in rng.uniform(0, 2 * np.pi, 9):
        a = rng.uniform(2.0, 4.0)
        depth = radius - rng.uniform(0.0, 0.6) * a
        pore = np.hypot(y - depth * np.sin(theta), x - depth * np.cos(theta)) < a
        fine[pore] = AIR
    plane = ndimage.gaussian_filter(fine.reshape(n, f, n, f).mean(axis=(1, 3)), 0.7)
    plane += rng.normal(0.0, noise, plane.shape)
    yc, xc = np.mgrid[:n, :n] - (n - 1) / 2
    return plane.astype(np.float32), int((np.hypot(yc, xc) < radius).sum())


def test_envelope_includes_the_pores_open_to_the_surface():
    # The bulk volume of a compact includes its open surface pores (Ch. 4.5's V); a gray
    # level leaves them out. The envelope's area is that of the disc within 0.1 %.
    planes, areas = zip(*(_pitted_disc(80.0, seed) for seed in range(3)), strict=True)
    level = air_threshold(np.stack(planes))
    truth = sum(areas)
    envelope = sum(int(slice_mask(p, level).sum()) for p in planes)
    at_level = sum(int(level_mask(p, level).sum()) for p in planes)
    assert abs(envelope - truth) / truth < 1e-3, (envelope - truth) / truth
    assert (truth - at_level) / truth > 3e-3  # the pores matter: the level misses them


@pytest.mark.parametrize("radius", [30.5, 61.0])
def test_envelope_of_a_plain_disc_is_the_disc(radius):
    plane, _ = _blurred_disc(radius, 0.7, n=160, noise=3.0)
    level = air_threshold(plane[None])
    yc, xc = np.mgrid[:160, :160] - 159 / 2
    truth = int((np.hypot(yc, xc) < radius).sum())
    assert slice_mask(plane, level).sum() == pytest.approx(truth, rel=2e-3)


def test_mask_volume_of_a_phantom():
    # 10 µm voxels, blur σ 0.7 voxel, noise σ 10; the truth is the phantom's cylinder,
    # pores open to its surface included. The midway air/Otsu level made this mask
    # +1.7 % too large, the partial-volume level −0.20 % (it leaves out the open pores).
    # The envelope's edge is about 0.035 voxel too deep on these phantoms (pores stamped
    # just below the surface), 2 ΔR/R = −0.10 % at this radius of 70 voxels and −0.03 %
    # at the benchmark's 145 (docs/ct-accuracy.md): the bound here is for R = 70.
    spec = PhantomSpec(shape=(12, 160, 160), diameter_mm=1.4, sucrose_size_um=(60.0, 150.0))
    acc = score_phantom(spec, n_discs=1, n_sectors=4, ring_width_mm=0.25)
    assert abs(acc.volume_error_pct) < 0.15, acc.volume_error_pct


def test_rim_ring_is_the_outermost_ring_with_specimen():
    from pipeline.ct import rim_ring

    assert rim_ring(np.array([1.0, 1.0, 0.3, 0.0, 0.0])).tolist() == [0, 0, 1, 0, 0]
    assert not rim_ring(np.zeros(3)).any()
    # r_max inside the specimen: the last ring is full and the edge lies beyond it
    assert not rim_ring(np.array([1.0, 1.002, 0.997])).any()
    assert rim_ring(np.array([1.0, 1.0, 0.95])).tolist() == [0, 0, 1]
