"""Classical orientation filters: Madgwick and Mahony (``ahrs``), VQF (``vqf``) (docs/methods.md).

Every function takes device-frame samples at a constant rate, ``acc (N,3)`` specific force in m/s²,
``gyr (N,3)`` rad/s, ``mag (N,3)`` µT (calibrated: the filters assume a sphere; ``None`` for the
6-axis variant), and returns ``q (N,4)`` unit, scalar first, device → the filter's own world frame:
z up, y along magnetic north (the horizontal field) with a magnetometer, heading arbitrary without.
They are scored after one heading offset per trajectory (``align: heading``, docs/metrics.md).

Library conventions, verified on synthetic data with a known orientation
(``tests/test_orientation_baselines.py``):

- ``ahrs`` and ``vqf`` quaternions are scalar first and map sensor → earth, so no reordering or
  conjugation is needed.
- ``ahrs.filters.Mahony`` and ``vqf`` use ENU (x east, y north, z up).
- ``ahrs.filters.Madgwick`` uses NWU (x north, y west, z up: its field reference is ``[bx, 0, bz]``
  and its initial ``ecompass(frame='NED')`` with an upward specific force gives north-west-up); it is
  turned into ENU by a +90° yaw, ``q_ENU = yaw(π/2) ⊗ q_NWU``.
- Units: the ``ahrs`` filters and ``vqf`` normalise the magnetometer (any unit, µT is fine) and the
  accelerometer; gyro in rad/s, accelerometer in m/s² (only its direction matters to ``ahrs``;
  ``vqf`` uses its magnitude for rest detection).
- ``ahrs`` skips a sample whose gyro is exactly zero (it returns the previous orientation, without a
  correction); real sensors never read exact zeros.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import vqf
from ahrs.filters import Madgwick, Mahony

from idol_lightning.geometry import from_yaw, normalize, quat_mul

_NWU_TO_ENU = from_yaw(np.array(np.pi / 2))


def check_imu_inputs(where: str, acc, gyr, mag, rate_hz: float):
    """Contiguous float64 ``(N, 3)`` copies of ``acc, gyr, mag`` (``mag`` may be ``None``).

    Raises ``ValueError`` naming ``where`` on a bad rate, shape, length mismatch or non-finite rows.
    """
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise ValueError(f"{where}: rate_hz must be a positive number, got {rate_hz}")
    out = {}
    for name, a in (("acc", acc), ("gyr", gyr), ("mag", mag)):
        if a is None:
            if name != "mag":
                raise ValueError(f"{where}: '{name}' is required")
            out[name] = None
            continue
        a = np.ascontiguousarray(a, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"{where}: '{name}' must have shape (N, 3), got {a.shape}")
        if len(a) < 2:
            raise ValueError(f"{where}: '{name}' needs at least 2 samples, got {len(a)}")
        if not np.isfinite(a).all():
            raise ValueError(f"{where}: '{name}' has {int((~np.isfinite(a)).any(axis=1).sum())} non-finite rows")
        if name != "acc" and len(a) != len(out["acc"]):
            raise ValueError(f"{where}: '{name}' has {len(a)} rows, 'acc' has {len(out['acc'])}")
        out[name] = a
    return out["acc"], out["gyr"], out["mag"]


def madgwick(acc, gyr, mag: Optional[np.ndarray], rate_hz: float, *, gain: Optional[float] = None) -> np.ndarray:
    """Madgwick's gradient-descent filter (``ahrs``), in ENU.

    ``gain`` is β (rad/s); default the authors' 0.041 with a magnetometer (MARG), 0.033 without.
    The first orientation comes from ``ahrs`` (``ecompass`` of the first sample with a magnetometer,
    gravity only without).
    """
    acc, gyr, mag = check_imu_inputs("madgwick", acc, gyr, mag, rate_hz)
    kwargs = {} if gain is None else {"gain": float(gain)}
    q_nwu = Madgwick(gyr=gyr, acc=acc, mag=mag, frequency=float(rate_hz), **kwargs).Q
    return normalize(quat_mul(_NWU_TO_ENU, q_nwu))


def mahony(acc, gyr, mag: Optional[np.ndarray], rate_hz: float, *, k_p: float = 1.0, k_i: float = 0.3,
           q0: Optional[np.ndarray] = None) -> np.ndarray:
    """Mahony's explicit complementary filter with gyro bias integral (``ahrs``), ENU.

    ``k_p`` (proportional, 1/s) and ``k_i`` (integral) default to ``ahrs``' 1.0 and 0.3. ``q0`` (4,)
    device → ENU start; default from the first sample (``am2q`` with a magnetometer).
    """
    acc, gyr, mag = check_imu_inputs("mahony", acc, gyr, mag, rate_hz)
    kwargs = {} if q0 is None else {"q0": np.asarray(q0, dtype=np.float64)}
    q = Mahony(gyr=gyr, acc=acc, mag=mag, frequency=float(rate_hz), k_P=float(k_p), k_I=float(k_i), **kwargs).Q
    return normalize(q)


def vqf_filter(acc, gyr, mag: Optional[np.ndarray], rate_hz: float, *, offline: bool = False, **params) -> np.ndarray:
    """VQF (Laidig & Seel 2023) with gyro bias estimation and magnetic disturbance rejection, ENU.

    ``offline=False`` runs the causal filter (``vqf.VQF.updateBatch``), as a phone would;
    ``offline=True`` the acausal ``vqf.offlineVQF``. ``params`` override the authors' defaults
    (``VQFParams``: ``tauAcc=3.0`` s, ``tauMag=9.0`` s, ...); unknown names raise ``TypeError``.
    Returns the 9D quaternion with a magnetometer, the 6D one without.
    """
    acc, gyr, mag = check_imu_inputs("vqf_filter", acc, gyr, mag, rate_hz)
    Ts = 1.0 / float(rate_hz)
    if offline:
        out = vqf.offlineVQF(gyr, acc, mag, Ts, params)
    else:
        out = vqf.VQF(Ts, **params).updateBatch(gyr, acc, mag)
    return normalize(out["quat6D"] if mag is None else out["quat9D"])
