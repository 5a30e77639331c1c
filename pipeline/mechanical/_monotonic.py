"""Monotonic and loading-unloading reductions: ultimate strength, residual strain, toe."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pipeline._errors import InputError
from pipeline.mechanical._signal import as_curve, initial_loading_end, noise_sigma

ULTIMATE_DROP_FRACTION = 0.01
"""Default confirming drop of the ultimate strength, as a fraction of the maximum stress."""

ULTIMATE_DROP_NOISE_FACTOR = 5.0
"""The default confirming drop is at least this many stress-noise standard deviations."""

RESIDUAL_NOISE_FACTOR = 3.0
"""Default zero-stress tolerance of the residual strain, in stress-noise deviations."""

RESIDUAL_BAND_FACTOR = 5.0
"""The residual strain is extrapolated from the samples below this many tolerances."""

TOE_WINDOW_FRACTION = 0.05
"""Local-slope window of the toe detection, as a fraction of the initial loading samples."""

TOE_LINEAR_TOLERANCE = 0.02
"""Windows whose slope is within this fraction of the steepest form the linear region..."""

TOE_SLOPE_NOISE_FACTOR = 3.0
"""... or within this many standard errors of the window slope, if that is larger."""


def ultimate_strength(
    strain: ArrayLike, stress: ArrayLike, *, drop: float | None = None
) -> tuple[float, float]:
    r"""Ultimate compressive strength of a monotonic test and the strain at which it occurs.

    Parameters
    ----------
    strain : (n,) array_like of float
        Nominal strain, compression positive.
    stress : (n,) array_like of float
        Nominal stress (MPa), compression positive.
    drop : float, optional
        Stress drop (MPa) below the running maximum that confirms the maximum as the
        ultimate strength. Default: the larger of 1 % of the maximum stress and five times
        the stress noise (estimated from second differences).

    Returns
    -------
    (float, float)
        ``(sigma_ultimate_MPa, strain_at_ultimate)``; ``(nan, nan)`` when the stress never
        drops by ``drop`` on the loading path (still rising or flowing at the end of the
        test, like 85-30 within 30 %, Ch. 4.3).

    Notes
    -----
    Only the loading path counts (up to the first strain reversal, else the maximum
    strain), so that the unloading of a test is not mistaken for softening. With the
    running maximum :math:`M_k = \max_{j \le k} \sigma_j`, the first sample :math:`k^*`
    with :math:`M_k - \sigma_k > \Delta` confirms the ultimate strength

    .. math:: \sigma_\mathrm{ultimate} = \max_{j < k^*} \sigma_j, \qquad
              \epsilon_\mathrm{ultimate} = \epsilon_{\arg\max_{j < k^*} \sigma_j}

    (the first sample attaining the maximum).
    """
    strain, stress = as_curve(strain, stress)
    if strain.size < 2:
        return float("nan"), float("nan")
    loading = stress[: initial_loading_end(strain) + 1]
    if drop is None:
        drop = max(
            ULTIMATE_DROP_FRACTION * float(loading.max()),
            ULTIMATE_DROP_NOISE_FACTOR * noise_sigma(loading),
        )
    drop = float(drop)
    if not (np.isfinite(drop) and drop > 0.0):
        raise InputError(f"drop: expected a positive stress (MPa), got {drop!r}")
    below = np.flatnonzero(np.maximum.accumulate(loading) - loading > drop)
    if below.size == 0:
        return float("nan"), float("nan")
    k = int(np.argmax(loading[: below[0]]))
    return float(loading[k]), float(strain[k])


def residual_strain(
    strain: ArrayLike, stress: ArrayLike, *, stress_tol: float | None = None
) -> float:
    r"""Residual strain of a loading-unloading test: where unloading reaches zero stress.

    Parameters
    ----------
    strain : (n,) array_like of float
        Nominal strain, compression positive.
    stress : (n,) array_like of float
        Nominal stress (MPa), compression positive.
    stress_tol : float, optional
        Stress (MPa) regarded as zero (load-cell resolution). Default: three times the
        stress noise estimated from second differences (0 for noise-free data).

    Returns
    -------
    float
        The residual strain; ``nan`` if the unloading branch never comes down to
        ``stress_tol`` (the test was stopped under load).

    Notes
    -----
    The unloading branch starts at the first strain peak (the end of the loading path).
    Its first sample :math:`k` with :math:`\sigma_k \le \sigma_\mathrm{tol}` marks the
    return to zero stress. Reading the strain there would be late by
    :math:`\sigma_\mathrm{tol} / (d\sigma/d\epsilon)`, which is large because the branch
    comes down to zero with a small slope (0.1-0.5 % strain for 3 standard deviations of
    the 500 N load cell's noise). Instead, a straight line is fitted to the last loaded
    samples, those before :math:`k` below :math:`5\sigma_\mathrm{tol}` (at least the two
    samples :math:`k-2, k-1`), and extrapolated to zero stress:

    .. math:: \sigma \approx a + b\,\epsilon \quad\Rightarrow\quad
              \epsilon_\mathrm{res} = -a / b

    exact for a branch that is straight near zero stress, whether the load cell then
    reads zero (the platen has left the specimen) or the line continues. If the fitted
    slope is not positive (noise only), the strain is interpolated between samples
    :math:`k-1` and :math:`k` to the level :math:`\sigma_\mathrm{tol}`.

    The thesis reads this strain off Figs 4.8-4.9 (1 % for 85-00, 2 % for 85-15) as the
    lower bound of the minimum cyclic strain level (Ch. 4.3).
    """
    strain, stress = as_curve(strain, stress)
    if strain.size < 2:
        return float("nan")
    tol = RESIDUAL_NOISE_FACTOR * noise_sigma(stress) if stress_tol is None else stress_tol
    tol = float(tol)
    if not (np.isfinite(tol) and tol >= 0.0):
        raise InputError(f"stress_tol: expected a non-negative stress (MPa), got {tol!r}")
    peak = initial_loading_end(strain)
    if stress[peak] <= tol:
        raise InputError(
            f"stress_MPa: expected a loaded specimen at the maximum strain (sample {peak}), "
            f"got {stress[peak]:g} MPa"
        )
    free = np.flatnonzero(stress[peak + 1 :] <= tol)
    if free.size == 0:
        return float("nan")
    k = peak + 1 + int(free[0])
    # the last loaded samples: after the last one above the band, at least k-2 and k-1
    above = np.flatnonzero(stress[peak:k] > RESIDUAL_BAND_FACTOR * tol)
    first = min(peak + int(above[-1]) + 1 if above.size else peak, k - 2)
    first = max(first, peak)
    if k - first >= 2:
        b, a = np.polyfit(strain[first:k], stress[first:k], 1)
        if b > 0.0:
            return float(-a / b)
    e0, e1, s0, s1 = strain[k - 1], strain[k], stress[k - 1], stress[k]
    return float(e0 + (tol - s0) * (e1 - e0) / (s1 - s0))


def _window_slopes(x: np.ndarray, y: np.ndarray, w: int) -> np.ndarray:
    """Least-squares slope dy/dx of every run of ``w`` consecutive samples."""

    def window_sum(v: np.ndarray) -> np.ndarray:
        c = np.concatenate(([0.0], np.cumsum(v)))
        return c[w:] - c[:-w]

    sx, sy = window_sum(x), window_sum(y)
    sxx, sxy = window_sum(x * x), window_sum(x * y)
    den = w * sxx - sx * sx
    slopes = np.full(den.shape, -np.inf)
    ok = den > 1e-12 * np.maximum(w * sxx, np.finfo(float).tiny)
    slopes[ok] = (w * sxy[ok] - sx[ok] * sy[ok]) / den[ok]
    return slopes


def detect_toe(strain: ArrayLike, stress: ArrayLike, *, max_strain: float | None = 0.05) -> float:
    r"""Machine-specimen mating offset: strain intercept of the initial linear loading.

    Parameters
    ----------
    strain : (n,) array_like of float
        Nominal strain, compression positive, starting at the first contact.
    stress : (n,) array_like of float
        Nominal stress (MPa), compression positive.
    max_strain : float or None
        Only the first loading path up to this strain is searched (default 5 %: the toe
        and the start of the quasi-linear region; the thesis puts the mating below about
        3 %, Ch. 4.4.1). Without the limit, a response that keeps steepening (85-30 to
        30 %) would put the "steepest point" at the end of loading. ``None`` searches the
        whole first loading path.

    Returns
    -------
    float
        Toe offset :math:`\epsilon_o \ge 0`; 0 when the extrapolated line meets zero stress
        at or before the first sample (no toe).

    Notes
    -----
    The initial nonlinear response up to about 3 % strain is the gradual mating of
    platen and specimen (Ch. 4.3, 4.4.1; compensated as an offset in Ch. 5.4.2). On the
    first loading path (up to the first strain reversal):

    1. the local slope :math:`E_j` is the least-squares slope over windows of 5 % of the
       samples (at least 5);
    2. the quasi-linear region spans all windows from the first to the last whose slope
       is within :math:`\max(0.02 \max_j E_j,\ 3 s_E)` of the steepest (a span, so that
       noise cannot split it), :math:`s_E = \hat\sigma \sqrt{12 / (w (w^2 - 1))} /
       \Delta\epsilon` being the standard error of the slope of a window of :math:`w`
       samples for stress noise :math:`\hat\sigma` and sample spacing
       :math:`\Delta\epsilon`;
    3. a straight line :math:`\sigma = E (\epsilon - \epsilon_o)` fitted to the centres of
       the region's windows gives the offset :math:`\epsilon_o` (the tangent at the steepest
       point, averaged over the region to be robust to noise).

    A response that steepens all the way (no linear region after the toe) has its
    steepest point at the end of loading; the tangent there would overstate the toe, as
    with any tangent construction (cf. ASTM D695 toe compensation).
    """
    strain, stress = as_curve(strain, stress)
    end = initial_loading_end(strain) + 1
    if max_strain is not None:
        beyond = np.flatnonzero(strain[:end] > max_strain)
        end = int(beyond[0]) if beyond.size else end
    e, s = strain[:end], stress[:end]
    if e.size < 10:
        raise InputError(
            f"strain_1: expected at least 10 samples on the first loading path, got {e.size}"
        )
    # 1. local slopes
    w = max(5, int(TOE_WINDOW_FRACTION * e.size))
    slopes = _window_slopes(e, s, w)
    steepest = int(np.argmax(slopes))
    if not slopes[steepest] > 0.0:
        raise InputError("stress_MPa: expected the stress to rise on the first loading path")
    # 2. quasi-linear region around the steepest window: slopes equal to the steepest
    # within 2 % or within the scatter that stress noise gives a window slope
    spacing = float(np.median(np.abs(np.diff(e))))
    slope_error = noise_sigma(s) * np.sqrt(12.0 / (w * (w * w - 1.0))) / max(spacing, 1e-300)
    margin = max(TOE_LINEAR_TOLERANCE * slopes[steepest], TOE_SLOPE_NOISE_FACTOR * slope_error)
    linear = np.flatnonzero(slopes >= slopes[steepest] - margin)
    # the whole span, so that noise dipping below the margin does not split the region
    centres = np.arange(linear[0], linear[-1] + 1) + w // 2
    if centres.size < 2:
        centres = np.arange(steepest, steepest + w)
    # 3. line through the region
    slope, intercept = np.polyfit(e[centres], s[centres], 1)
    return max(float(-intercept / slope), 0.0)


def compensate_toe(
    strain: ArrayLike, stress: ArrayLike, offset: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""Remove the mating toe: shift the strain by the offset and zero the toe samples.

    Parameters
    ----------
    strain : (n,) array_like of float
        Nominal strain, compression positive.
    stress : (n,) array_like of float
        Nominal stress (MPa), compression positive.
    offset : float
        Toe offset :math:`\epsilon_o \ge 0` (e.g. from :func:`detect_toe`).

    Returns
    -------
    (strain, stress) : two (n,) float64 ndarray
        :math:`\epsilon - \epsilon_o` and the stress; the samples of the toe (before the
        strain first reaches :math:`\epsilon_o`) are set to zero strain and zero stress.
        The length is kept, so the arrays stay aligned with time and the other channels.

    Notes
    -----
    The model strain of the calibration is :math:`\epsilon - \epsilon_o` (Ch. 5.4.2). The
    load carried during the mating is an artefact of the platen contact and is discarded
    with the toe; it contributes nothing to the dissipated energy afterwards.
    """
    strain, stress = as_curve(strain, stress)
    offset = float(offset)
    if not (np.isfinite(offset) and offset >= 0.0):
        raise InputError(f"toe_offset_1: expected a non-negative strain, got {offset!r}")
    reached = np.flatnonzero(strain >= offset)
    if reached.size == 0:
        raise InputError(
            f"toe_offset_1: offset {offset:g} exceeds the largest strain {strain.max():g}"
        )
    toe = int(reached[0])
    shifted, load = strain - offset, stress.copy()
    shifted[:toe] = 0.0
    load[:toe] = 0.0
    return shifted, load
