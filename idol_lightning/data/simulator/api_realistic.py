"""A phone API that errs as real phone fusion does (``data.simulate.api=realistic``; docs/data.md).

The ``vqf`` API (:mod:`~idol_lightning.data.simulator.api_filter`) is a 2023 research filter with a
hard iron known to 2 µT and magnetic-disturbance rejection: better than real phones (docs/results.md,
"The simulator and its realism"). This model keeps the same sensors and replaces what real phones do
differently, each from a published source, never from any method's results:

* **Hard-iron estimate** (:mod:`~idol_lightning.data.simulator.os_hard_iron`): the OS starts each
  recording from the estimate it stored before, off by ``START_HARD_IRON_ERROR_UT`` per axis, and
  re-learns it in 3 s batch sphere fits that accept any batch with enough spread, disturbed or not
  (CHRE ``mag_cal``). ``START_HARD_IRON_ERROR_UT`` = 2.8 µT is the per-axis RMS of
  Android's own converged estimate against a field + hard-iron fit on the 38 NoDist files of the
  Tyrex Nexus 5 recordings (``summary.csv``: ``android_hard_iron_median_*`` − ``d_mag_hard_iron_uT_*``,
  per axis 1.5 / 4.1 / 2.3 µT RMS, median |error| 4.1 µT); docs/data.md gives the command.
* **Fusion**: Android's sensor service (AOSP ``frameworks/native/services/sensorservice/Fusion.cpp``)
  is an extended Kalman filter on attitude and gyro bias with gyro variance ``GYRO_VAR`` =
  1e-7 rad²/s, bias variance 1e-12 (rad/s)²/s, accelerometer σ ``ACC_STDEV`` = 0.015 m/s² (scaled by
  ``e^√| |a| − g |`` during motion) and magnetometer σ ``MAG_STDEV`` = 0.1 µT on the horizontal field.
  It *accepts every reading whose norm lies within 10–100 µT* (``MAG_NORM_GATE_UT``): no magnetic
  disturbance rejection. Its steady-state correction time constant for a vector measured with σ
  (rad) at ``f`` Hz is ``τ = √(σ² / (f · GYRO_VAR))`` (:func:`kalman_time_constant`); with the
  Nexus 5's rates (magnetometer 50 Hz, accelerometer 200 Hz; the Tyrex README) and the simulated
  horizontal field (≈ 24 µT) that is about 2 s for heading and 1 s for tilt while walking
  (``| |a| − g |`` ≈ 1.5 m/s²). The simulated phone runs VQF with these time constants
  (``tauMag``, ``tauAcc``), its disturbance rejection off, and readings outside the norm gate
  dropped.
* **Gyro bias**: the EKF's bias state barely moves (variance 1e-12 (rad/s)²/s from P = 0), so the
  fused gyro is the HAL's calibrated one, which learns the bias while the phone rests: VQF's rest
  bias estimation on, its motion bias estimation off.
* **Heading at start-up**: the EKF starts from the first accelerometer and magnetometer samples
  (``checkInitComplete``) with P = 0, i.e. with the magnetic heading, disturbed or not, under the
  stored hard-iron estimate; VQF's first-sample initialisation does the same, and both converge
  within the ≈ 2 s heading time constant.

Causal, in the same API reference frame as ``vqf`` (a constant yaw from magnetic ENU).
"""
from __future__ import annotations

import math

import numpy as np
import vqf

from idol_lightning.data.simulator.motion import DT
from idol_lightning.data.simulator.os_hard_iron import online_hard_iron
from idol_lightning.geometry.quaternion import from_yaw, normalize, quat_mul

START_HARD_IRON_ERROR_UT = 2.8  # µT per axis, Android's converged estimate on the Nexus 5 (above)
GYRO_VAR = 1e-7  # rad²/s, AOSP Fusion.cpp DEFAULT_GYRO_VAR
ACC_STDEV = 0.015  # m/s², AOSP DEFAULT_ACC_STDEV
MAG_STDEV = 0.1  # µT, AOSP DEFAULT_MAG_STDEV
MAG_NORM_GATE_UT = (10.0, 100.0)  # µT, AOSP MIN/MAX_VALID_MAGNETIC_FIELD
NOMINAL_GRAVITY = 9.81  # m/s², AOSP NOMINAL_GRAVITY
MAG_RATE_HZ = 50.0  # Hz, Nexus 5 magnetometer (Tyrex README: 49.6 Hz)
ACC_RATE_HZ = 200.0  # Hz, Nexus 5 accelerometer (198.6 Hz)
HORIZONTAL_FIELD_UT = 24.0  # µT, the simulated Earth field's horizontal part (50 µT at 61° dip)
WALKING_ACC_DEVIATION = 1.5  # m/s², typical | |a| − g | of a hand-held phone while walking


def kalman_time_constant(sigma: float, rate_hz: float, process_var: float = GYRO_VAR) -> float:
    """Steady-state time constant (s) of a Kalman correction: a random-walk angle (``process_var`` rad²/s)
    measured with ``sigma`` rad at ``rate_hz``: gain ``√(q / (σ²/f))`` per second, τ its inverse."""
    return math.sqrt(sigma**2 / (rate_hz * process_var))


def fusion_time_constants() -> tuple[float, float]:
    """``(tau_acc, tau_mag)`` in s of Android's fusion with the AOSP constants (module docstring)."""
    sigma_acc = ACC_STDEV / NOMINAL_GRAVITY * math.exp(math.sqrt(WALKING_ACC_DEVIATION))
    sigma_mag = MAG_STDEV / HORIZONTAL_FIELD_UT
    return kalman_time_constant(sigma_acc, ACC_RATE_HZ), kalman_time_constant(sigma_mag, MAG_RATE_HZ)


def gate_field_norm(mag: np.ndarray) -> np.ndarray:
    """``mag (N, 3)`` µT with readings outside ``MAG_NORM_GATE_UT`` set to zero (VQF skips zero samples)."""
    norm = np.linalg.norm(mag, axis=-1)
    keep = (norm >= MAG_NORM_GATE_UT[0]) & (norm <= MAG_NORM_GATE_UT[1])
    return np.where(keep[:, None], mag, 0.0)


def realistic_api_orientation(gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray, start_hard_iron: np.ndarray,
                              frame_yaw: float, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Orientation ``(N, 4)`` (device → API frame) and the OS hard-iron estimate ``(N, 3)`` µT.

    ``gyr`` rad/s, ``acc`` specific force m/s², ``mag`` raw µT ``(N, 3)`` each; ``start_hard_iron`` (µT)
    is the OS's stored estimate when the recording starts; ``frame_yaw`` (rad) as in ``vqf``.
    """
    hard_iron, _ = online_hard_iron(mag, start_hard_iron, rate=1.0 / dt)
    tau_acc, tau_mag = fusion_time_constants()
    filt = vqf.VQF(dt, tauAcc=tau_acc, tauMag=tau_mag, magDistRejectionEnabled=False,
                   motionBiasEstEnabled=False, restBiasEstEnabled=True)
    out = filt.updateBatch(np.ascontiguousarray(gyr, dtype=np.float64), np.ascontiguousarray(acc, dtype=np.float64),
                           np.ascontiguousarray(gate_field_norm(mag - hard_iron), dtype=np.float64))
    return normalize(quat_mul(from_yaw(np.array(frame_yaw)), out["quat9D"])), hard_iron
