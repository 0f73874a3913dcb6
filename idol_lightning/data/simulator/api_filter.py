"""The phone's own orientation estimate (``iphoneOrient*``): a classical 9-axis filter on its sensors.

Two models (``data.simulate.api``, :data:`API_MODELS`): ``vqf`` (the default, below) and
``realistic`` (:mod:`~idol_lightning.data.simulator.api_realistic`: an Android-like OS hard-iron
estimate and fusion, as poor as real phones).

CoreMotion is not available, so the simulated phone runs VQF (Laidig & Seel 2023, the causal
filter at the authors' defaults, 9D: gyroscope + accelerometer + magnetometer) on the simulated
noisy readings, after the coarse hard-iron correction a phone has from its own background
calibration. Causal, as a phone's estimate is: each sample sees only the past. Its errors therefore
come from what misleads such filters on a real phone: magnetic distortion in the building,
residual hard/soft iron, accelerations, gyro bias. VQF's 9D output maps the device frame to an
East-North-Up frame of *magnetic* north; the API then reports it in its own reference frame,
rotated from that by a constant yaw (like CoreMotion's arbitrary-heading reference frames).
"""
from __future__ import annotations

import numpy as np
import vqf

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.simulator.motion import DT
from idol_lightning.geometry.quaternion import from_yaw, normalize, quat_mul

API_MODELS = ("vqf", "realistic")


def check_api_model(api: str) -> str:
    """``api`` if it is one of :data:`API_MODELS`; else a :class:`ConfigError` naming the choices."""
    if api not in API_MODELS:
        raise ConfigError(f"api={api!r} (data.simulate.api, idol-data simulate --api) is not a phone API model; "
                          f"choose one of {', '.join(API_MODELS)}")
    return api


def api_orientation(gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray, hard_iron_estimate: np.ndarray,
                    frame_yaw: float, dt: float = DT) -> np.ndarray:
    """Orientation ``(N, 4)`` (device → API reference frame) from phone readings ``(N, 3)`` each.

    ``gyr`` rad/s, ``acc`` specific force m/s², ``mag`` raw µT; ``hard_iron_estimate`` (µT) is
    subtracted from ``mag`` first; ``frame_yaw`` (rad) rotates VQF's magnetic ENU frame about z.
    """
    out = vqf.VQF(dt).updateBatch(np.ascontiguousarray(gyr, dtype=np.float64),
                                  np.ascontiguousarray(acc, dtype=np.float64),
                                  np.ascontiguousarray(mag - hard_iron_estimate, dtype=np.float64))
    return normalize(quat_mul(from_yaw(np.array(frame_yaw)), out["quat9D"]))
