"""Plain gyro integration from a given initial orientation (the dead-reckoning orientation baseline)."""
from __future__ import annotations

from typing import Union

import numpy as np

from idol_lightning.geometry import integrate_gyro, normalize


def gyro_integration(gyr, q0, dt: Union[float, np.ndarray]) -> np.ndarray:
    """Orientations ``q (N,4)`` (device → the frame of ``q0``) from body rates ``gyr (N,3)`` rad/s.

    ``q[0] = q0`` and ``q[k] = q[k−1] ⊗ exp(ω_k·dt_k/2)`` for ``k ≥ 1``: sample ``k``'s rate covers
    ``t_{k−1} → t_k`` (the EKF's convention; ``gyr[0]`` is not used). ``dt`` is a scalar (s) or
    ``(N,)`` with ``dt[k] = t_k − t_{k−1}`` (``dt[0]`` not used).
    """
    gyr = np.asarray(gyr, dtype=np.float64)
    q0 = np.asarray(q0, dtype=np.float64)
    if gyr.ndim != 2 or gyr.shape[1] != 3 or len(gyr) < 1:
        raise ValueError(f"gyro_integration: 'gyr' must have shape (N, 3) with N >= 1, got {gyr.shape}")
    if q0.shape != (4,) or not np.isfinite(q0).all() or np.linalg.norm(q0) < 1e-6:
        raise ValueError(f"gyro_integration: 'q0' must be a finite non-zero quaternion (4,), got {q0}")
    if not np.isfinite(gyr).all():
        raise ValueError("gyro_integration: 'gyr' has non-finite samples")
    dt = np.asarray(dt, dtype=np.float64)
    if dt.ndim == 1:
        if dt.shape != (len(gyr),):
            raise ValueError(f"gyro_integration: 'dt' must be a scalar or ({len(gyr)},), got {dt.shape}")
        dt = dt[1:]
    elif dt.ndim != 0:
        raise ValueError(f"gyro_integration: 'dt' must be a scalar or (N,), got {dt.shape}")
    return normalize(integrate_gyro(normalize(q0), gyr[1:], dt))
