"""Smooth random signals: Gaussian low-pass filtering by FFT convolution (cost independent of width).

Every smooth quantity of the simulator (walking speed, gait drifts, hand tilt, ground-truth error)
is white noise or a step signal passed through :func:`gaussian_smooth`, which makes it C∞ in time.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import oaconvolve


def gaussian_kernel(sigma: float) -> np.ndarray:
    """Normalised Gaussian kernel of standard deviation ``sigma`` samples, truncated at 4σ."""
    radius = max(int(np.ceil(4.0 * sigma)), 1)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / max(sigma, 1e-9)) ** 2)
    return k / k.sum()


def gaussian_smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian-smooth ``x`` along axis 0 by ``sigma`` samples, extending the ends by their values."""
    x = np.asarray(x, dtype=np.float64)
    if sigma <= 0:
        return x.copy()
    k = gaussian_kernel(sigma)
    r = len(k) // 2
    padded = np.pad(x, [(r, r)] + [(0, 0)] * (x.ndim - 1), mode="edge")
    k = k.reshape((-1,) + (1,) * (x.ndim - 1))
    return oaconvolve(padded, k, mode="valid", axes=0)


def smooth_noise(rng: np.random.Generator, n: int, sigma: float, dims: int = 1) -> np.ndarray:
    """Low-pass Gaussian noise ``(n, dims)`` with unit standard deviation and correlation time ``sigma`` samples."""
    k = gaussian_kernel(sigma)
    r = len(k) // 2
    white = rng.standard_normal((n + 2 * r, dims))
    out = oaconvolve(white, k[:, None], mode="valid", axes=0)
    return out / np.sqrt(np.sum(k**2))


def band_noise(rng: np.random.Generator, n: int, sigma_fast: float, sigma_slow: float, dims: int = 1) -> np.ndarray:
    """Band-pass noise ``(n, dims)`` with unit standard deviation: fast low-pass minus its slow trend."""
    fast = smooth_noise(rng, n, sigma_fast, dims)
    band = fast - gaussian_smooth(fast, sigma_slow)
    return band / max(float(band.std()), 1e-12)
