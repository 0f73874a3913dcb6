"""How much a horizontal path oscillates sideways at the gait's frequencies (the "wiggle").

A walked path is split into its smoothed course and the offset from it: ``s = G_σ * p`` (a Gaussian
of ``smooth_s`` seconds, which passes the slow course and turns but keeps < 1e-5 of anything at the
stride frequency, ~0.8–1.1 Hz, for σ = 1 s), the course's unit direction ``u = ṡ/|ṡ|`` and its left
normal ``n = (−u_y, u_x)``. The **lateral offset** is ``(p − s)·n`` (m, positive to the left of the
direction of travel), the **forward offset** ``(p − s)·u``. World x-y in m, time in s, rates in Hz.

The **band amplitude** of a signal over a frequency band is ``√(2 ∫_band PSD(f) df)`` (m): the
amplitude of the one sinusoid with the same power in the band (a sinusoid of amplitude ``A`` inside
the band gives ``A``). The PSD is Welch's (Hann windows of ``segment_s``, half overlap) over the
contiguous runs of the ``mask`` (walking samples) that are at least one segment long.

The gait's frequencies come from the ground truth's height: the device bounces once per step, so the
height's spectral peak in 1.2–3 Hz is the step frequency and half of it the stride frequency (one
left and one right step, the period of the sideways sway).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import csd, welch

SMOOTH_S = 1.0  # s, σ of the Gaussian that gives the course of a path
SEGMENT_S = 10.24  # s, Welch segment (0.1 Hz resolution at 100 Hz)
STEP_BAND_HZ = (1.2, 3.0)  # where the step frequency is looked for (the simulator: 1.6–2.2 Hz × √pace)
MIN_SPEED = 0.5  # m/s, smoothed ground-truth speed above which a sample counts as walking


@dataclass(frozen=True)
class PathOffsets:
    """A path's offsets from its own smoothed course (m) and the course's speed (m/s), all ``(N,)``."""

    lateral: np.ndarray
    forward: np.ndarray
    speed: np.ndarray


def _course(p: np.ndarray, rate_hz: float, smooth_s: float) -> tuple[np.ndarray, ...]:
    """``(course (N, 2) m, direction u (N, 2), left normal (N, 2), speed (N,) m/s)`` of ``p (N, 2)``."""
    course = gaussian_filter1d(p, smooth_s * rate_hz, axis=0, mode="nearest")
    velocity = np.gradient(course, axis=0) * rate_hz
    speed = np.linalg.norm(velocity, axis=1)
    u = np.divide(velocity, speed[:, None], out=np.zeros_like(velocity), where=speed[:, None] > 1e-9)
    return course, u, np.column_stack([-u[:, 1], u[:, 0]]), speed


def _xy(p: np.ndarray, what: str) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)[:, :2]
    if not np.isfinite(p).all():
        raise ValueError(f"{what} has non-finite positions")
    return p


def path_offsets(p: np.ndarray, rate_hz: float, smooth_s: float = SMOOTH_S) -> PathOffsets:
    """Offsets of ``p (N, ≥2)`` m (x-y used) from its Gaussian-smoothed course (module docstring).

    Where the course does not move (speed 0) the direction is undefined and both offsets are 0.
    """
    p = _xy(p, "path_offsets: the path")
    course, u, left, speed = _course(p, rate_hz, smooth_s)
    d = p - course
    return PathOffsets(lateral=(d * left).sum(axis=1), forward=(d * u).sum(axis=1), speed=speed)


def project_error(p_est: np.ndarray, p_gt: np.ndarray, rate_hz: float,
                  smooth_s: float = SMOOTH_S) -> tuple[np.ndarray, np.ndarray]:
    """The estimate's error ``p_est − p_gt`` (m) split along the ground truth's course: ``(lateral,
    forward)``, each ``(N,)`` (left normal and direction of the smoothed ground-truth path)."""
    p_est, p_gt = _xy(p_est, "project_error: the estimate"), _xy(p_gt, "project_error: the ground truth")
    _, u, left, _ = _course(p_gt, rate_hz, smooth_s)
    e = p_est - p_gt
    return (e * left).sum(axis=1), (e * u).sum(axis=1)


def runs(mask: np.ndarray, min_length: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` of the contiguous True runs of ``mask`` at least ``min_length`` long."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2]) if b - a >= min_length]


def welch_psd(x: np.ndarray, mask: np.ndarray, rate_hz: float,
              segment_s: float = SEGMENT_S) -> tuple[np.ndarray, np.ndarray, int]:
    """``(f Hz, PSD m²/Hz, segments)``: Welch's PSD of ``x (N,)`` over the runs of ``mask`` at least one
    segment long (each run's linear trend removed), the runs averaged by their number of segments.
    ``segments`` 0 (and a zero PSD) when no run is long enough."""
    nperseg = int(round(segment_s * rate_hz))
    f = np.fft.rfftfreq(nperseg, 1.0 / rate_hz)
    total, count = np.zeros_like(f), 0
    for a, b in runs(mask, nperseg):
        _, psd = welch(x[a:b], fs=rate_hz, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                       detrend="linear", scaling="density")
        k = 1 + (b - a - nperseg) // (nperseg // 2)
        total += k * psd
        count += k
    return f, total / max(count, 1), count


def band_transfer(x: np.ndarray, y: np.ndarray, mask: np.ndarray, rate_hz: float, band: tuple[float, float],
                  segment_s: float = SEGMENT_S) -> complex:
    """``Σ_band S_xy / Σ_band S_xx`` (complex): how ``y`` follows ``x`` in ``band`` (Hz) over the runs of
    ``mask`` (Welch cross-spectrum, as :func:`welch_psd`): ``|H|`` its gain, ``angle(H)`` the phase of
    ``y`` after ``x``. NaN when no run is one segment long or ``x`` has no power there."""
    nperseg = int(round(segment_s * rate_hz))
    sxy, sxx, f = 0j, 0.0, None
    for a, b in runs(mask, nperseg):
        kw = dict(fs=rate_hz, window="hann", nperseg=nperseg, noverlap=nperseg // 2, detrend="linear")
        f, cross = csd(x[a:b], y[a:b], **kw)
        _, auto = welch(x[a:b], **kw)
        inside = (f >= band[0]) & (f <= band[1])
        sxy += cross[inside].sum() * (b - a)
        sxx += auto[inside].sum() * (b - a)
    return complex(sxy / sxx) if sxx > 0 else complex(np.nan, np.nan)


def band_amplitude(f: np.ndarray, psd: np.ndarray, band: tuple[float, float]) -> float:
    """``√(2 ∫_band PSD df)`` (m): the equivalent sinusoid amplitude in ``band`` (Hz, inclusive)."""
    inside = (f >= band[0]) & (f <= band[1])
    df = f[1] - f[0]
    return float(np.sqrt(2.0 * psd[inside].sum() * df))


def step_frequency(z: np.ndarray, mask: np.ndarray, rate_hz: float, band: tuple[float, float] = STEP_BAND_HZ,
                   segment_s: float = SEGMENT_S) -> float:
    """The step frequency (Hz): the peak of the height's PSD (``z (N,)`` m, ground truth) in ``band``
    over the walking samples; NaN when no walking run is one segment long."""
    f, psd, count = welch_psd(np.asarray(z, dtype=np.float64), mask, rate_hz, segment_s)
    if count == 0:
        return float("nan")
    inside = (f >= band[0]) & (f <= band[1])
    return float(f[inside][np.argmax(psd[inside])])


def walking_mask(speed: np.ndarray, min_speed: float = MIN_SPEED) -> np.ndarray:
    """Samples whose smoothed ground-truth speed (m/s) is above ``min_speed``."""
    return np.asarray(speed) > min_speed
