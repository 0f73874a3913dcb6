"""Sensor error models: the phone's and the rig's IMU, the phone's magnetometer (docs/data.md).

IMU readings are ``true + turn-on bias + bias random walk + white noise`` per axis, in the sensor's
own frame, sampled at 100 Hz. The magnetometer reads ``S · (Rᵀ B_world(p)) + h + noise`` with a
soft-iron matrix ``S`` (scale errors and a small symmetric skew) and a hard-iron offset ``h``
(hundreds of µT, as on a real iPhone) in the device frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from idol_lightning.data.simulator.motion import DT, RATE
from idol_lightning.geometry.quaternion import quat_conj, quat_rotate


@dataclass(frozen=True)
class ImuErrorModel:
    """Per-axis error magnitudes (1σ) of a gyroscope and accelerometer pair."""

    gyro_noise: float  # rad/s per sample (100 Hz)
    gyro_bias: float  # rad/s, turn-on bias
    gyro_bias_walk: float  # rad/s/√s, bias random walk
    acc_noise: float  # m/s² per sample
    acc_bias: float  # m/s², turn-on bias
    acc_bias_walk: float  # m/s²/√s


PHONE_IMU = ImuErrorModel(gyro_noise=0.004, gyro_bias=0.01, gyro_bias_walk=2e-4,
                          acc_noise=0.02, acc_bias=0.05, acc_bias_walk=1e-3)
RIG_IMU = ImuErrorModel(gyro_noise=0.001, gyro_bias=0.002, gyro_bias_walk=3e-5,
                        acc_noise=0.006, acc_bias=0.01, acc_bias_walk=2e-4)
MAG_NOISE = 0.5  # µT per sample


@dataclass(frozen=True)
class Magnetometer:
    """Hard- and soft-iron distortion of the phone's magnetometer (device frame)."""

    hard_iron: np.ndarray  # (3,) µT
    soft_iron: np.ndarray  # (3, 3)
    noise: float = MAG_NOISE  # µT per sample

    def calibrate(self, mag: np.ndarray) -> np.ndarray:
        """Invert the distortion: the device-frame field (µT) from raw readings ``(N, 3)``."""
        return np.linalg.solve(self.soft_iron, (mag - self.hard_iron).T).T


def make_phone_magnetometer(rng: np.random.Generator) -> Magnetometer:
    """The single phone's magnetometer: hard iron up to ±300 µT per axis, scale ±5 %, skew up to ±2 %."""
    hard = rng.uniform(-300.0, 300.0, 3)
    return Magnetometer(hard_iron=hard, soft_iron=soft_iron_matrix(rng, scale=0.05, skew=0.02))


def soft_iron_matrix(rng: np.random.Generator, scale: float, skew: float) -> np.ndarray:
    """A symmetric soft-iron matrix ``(3, 3)``: diagonal ``1 ± scale``, off-diagonal ``± skew`` (uniform)."""
    off = rng.uniform(-skew, skew, 3)
    soft = np.diag(1.0 + rng.uniform(-scale, scale, 3))
    soft[0, 1] = soft[1, 0] = off[0]
    soft[0, 2] = soft[2, 0] = off[1]
    soft[1, 2] = soft[2, 1] = off[2]
    return soft


def _drifting_bias(rng: np.random.Generator, n: int, turn_on: float, walk: float) -> np.ndarray:
    return turn_on * rng.standard_normal(3) + np.cumsum(walk * np.sqrt(DT) * rng.standard_normal((n, 3)), axis=0)


def imu_readings(specific_force: np.ndarray, omega: np.ndarray, model: ImuErrorModel,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Noisy ``(acc m/s², gyr rad/s)`` from true specific force and body rate ``(N, 3)``."""
    n = len(omega)
    gyr = omega + _drifting_bias(rng, n, model.gyro_bias, model.gyro_bias_walk) + model.gyro_noise * rng.standard_normal((n, 3))
    acc = specific_force + _drifting_bias(rng, n, model.acc_bias, model.acc_bias_walk) + model.acc_noise * rng.standard_normal((n, 3))
    return acc, gyr


def magnetometer_readings(q: np.ndarray, field_world: np.ndarray, magnetometer: Magnetometer,
                          rng: np.random.Generator) -> np.ndarray:
    """Raw readings (µT) of the field ``field_world (N, 3)`` seen by a device at orientation ``q``."""
    b_device = quat_rotate(quat_conj(q), field_world)
    return b_device @ magnetometer.soft_iron.T + magnetometer.hard_iron + magnetometer.noise * rng.standard_normal(b_device.shape)


def resampled_from(readings: np.ndarray, rate: float) -> np.ndarray:
    """``readings (N, 3)`` on the 100 Hz grid as a sensor sampling at ``rate`` Hz delivers them once
    linearly resampled onto that grid: every ``100 / rate``-th sample kept (an integer step), the
    samples between interpolated, those after the last kept one held. ``rate`` 100: unchanged."""
    step = RATE / rate
    if step < 1.0 or abs(step - round(step)) > 1e-9:
        raise ValueError(f"sensor rate {rate} Hz: must divide {RATE:g} Hz")
    step = int(round(step))
    if step == 1:
        return readings
    n = len(readings)
    kept = np.arange(0, n, step)
    grid = np.arange(n)
    return np.stack([np.interp(grid, kept, readings[kept, k]) for k in range(readings.shape[1])], axis=1)
