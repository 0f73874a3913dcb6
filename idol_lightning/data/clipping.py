"""Accelerometer saturation: samples where an axis sits on the sensor's range limit.

A phone's accelerometer saturates at its range (the LG Nexus 5 at ±2 g: 19.55 m/s², Michel et al.
2018, the Tyrex benchmark's README): while an axis is beyond it, the sensor reports one repeated
extreme value, a plateau, instead of the true specific force. Per axis and sign, the extreme value
of the file is a plateau when at least :data:`MIN_PLATEAU_SAMPLES` samples lie within
:data:`PLATEAU_TOLERANCE` (relative) of it and it is at least :data:`MIN_SATURATION` m/s² (so the
repeated readings of a phone lying still, quantized, are not taken for saturation). The level is
per axis and sign (a factory calibration applied after the clipping shifts it by a few 0.01 m/s²).
Linear resampling of a clipped stream keeps the plateau where two neighbouring readings were both
clipped; the samples interpolated between a clipped and an unclipped reading are not counted.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: samples at the extreme (within the tolerance) that make it a plateau.
MIN_PLATEAU_SAMPLES = 3
#: relative tolerance of "at the extreme" (float32 rounding is 6e-8; resampling leaves the plateau exact).
PLATEAU_TOLERANCE = 1e-4
#: m/s²; no smartphone accelerometer range is below 1.5 g, so no plateau below this is saturation.
MIN_SATURATION = 1.5 * 9.80665
AXES = "xyz"


@dataclass(frozen=True)
class Clipping:
    """Clipped samples of one file: ``mask (N,)`` (any axis clipped) and the plateaus found,
    ``levels`` as ``("+y", 19.553)``: axis with sign, and its value in m/s² (magnitude)."""

    mask: np.ndarray
    levels: tuple[tuple[str, float], ...]

    @property
    def count(self) -> int:
        return int(self.mask.sum())

    @property
    def fraction(self) -> float:
        return float(self.mask.mean()) if len(self.mask) else 0.0

    def describe(self) -> str:
        where = ", ".join(f"{axis} at {level:.3f} m/s²" for axis, level in self.levels)
        return f"{self.count} samples ({100 * self.fraction:.1f} %) with an axis clipped ({where})"


def detect_clipping(acc: np.ndarray) -> Clipping:
    """The saturation plateaus of ``acc (N, 3)`` (m/s², device frame; module docstring)."""
    acc = np.asarray(acc, dtype=np.float64)
    if acc.ndim != 2 or acc.shape[1] != 3:
        raise ValueError(f"accelerometer readings of shape {acc.shape}, expected (N, 3)")
    mask = np.zeros(len(acc), dtype=bool)
    levels = []
    for k in range(3):
        column = acc[:, k]
        finite = np.isfinite(column)
        if not finite.any():
            continue
        for sign, label in ((1.0, "+"), (-1.0, "-")):
            v = sign * column
            extreme = float(np.max(v[finite]))
            if extreme < MIN_SATURATION:
                continue
            at = finite & (v >= extreme * (1.0 - PLATEAU_TOLERANCE))
            if at.sum() >= MIN_PLATEAU_SAMPLES:
                mask |= at
                levels.append((f"{label}{AXES[k]}", extreme))
    return Clipping(mask=mask, levels=tuple(levels))
