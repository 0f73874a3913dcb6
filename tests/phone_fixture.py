"""Synthetic phone recordings: a plain table and Sensor Logger exports of one known motion.

The phone stands upright (rotated +90° about the world x axis: its y axis points up, its screen
faces the walker's horizon) and turns about the vertical at ``YAW_RATE``, in a uniform field
``FIELD_UT`` plus a hard-iron offset. So, in the phone frame: the specific force is ``+g`` along
``y``, the rotation rate ``YAW_RATE`` about ``y``. Sensor Logger's iOS files carry the opposite
acceleration sign (COORDINATES.md), Android's the specific force's; acceleration without gravity
is zero (the phone does not translate).
"""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

G = 9.80665
YAW_RATE = 0.3  # rad/s about world z
T0_NS = 1_700_000_000_000_000_000  # ns, Unix epoch of the first sample
FIELD_UT = np.array([20.0, 0.0, -40.0])  # µT, world frame (north-ish, down)
HARD_IRON_UT = np.array([15.0, -30.0, 8.0])
TILT = Rotation.from_euler("x", 90, degrees=True)  # phone → world at yaw 0


def orientation(t: np.ndarray) -> Rotation:
    """Phone → world at ``t`` s from the start."""
    return Rotation.from_euler("z", YAW_RATE * np.asarray(t)[:, None]) * TILT


def motion(t: np.ndarray) -> dict[str, np.ndarray]:
    """Canonical signals at ``t``: specific force m/s², gyro rad/s, raw mag µT (phone frame), q (w, x, y, z)."""
    R = orientation(t)
    n = len(t)
    return {"acc": R.inv().apply(np.tile([0.0, 0.0, G], (n, 1))),
            "gyr": R.inv().apply(np.tile([0.0, 0.0, YAW_RATE], (n, 1))),
            "mag": R.inv().apply(np.tile(FIELD_UT, (n, 1))) + HARD_IRON_UT,
            "q": R.as_quat()[:, [3, 0, 1, 2]]}


def clock(seconds: float, rate_hz: float, seed: int, offset_s: float = 0.0) -> np.ndarray:
    """Jittered sample times (s from the start) as a phone logs them."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz)
    return offset_s + np.arange(n) / rate_hz + rng.uniform(-0.1, 0.1, n) / rate_hz


def write_table(path: Path, seconds: float = 30.0, rate_hz: float = 100.0, acc_unit: str = "m/s2",
                magnetometer: bool = True, ground_truth: bool = False) -> Path:
    """A plain table with the default column names (time s, acc m/s² or g, specific-force sign)."""
    t = clock(seconds, rate_hz, seed=1)
    s = motion(t)
    acc = s["acc"] / (G if acc_unit == "g" else 1.0)
    columns = {"time": 1.7e9 + t, **dict(zip(["acc_x", "acc_y", "acc_z"], acc.T)),
               **dict(zip(["gyr_x", "gyr_y", "gyr_z"], s["gyr"].T)),
               **dict(zip(["q_w", "q_x", "q_y", "q_z"], s["q"].T))}
    if magnetometer:
        columns.update(zip(["mag_x", "mag_y", "mag_z"], s["mag"].T))
    if ground_truth:
        columns.update(zip(["gt_q_w", "gt_q_x", "gt_q_y", "gt_q_z"], s["q"].T))
        columns.update(zip(["gt_x", "gt_y", "gt_z"], np.column_stack([0.8 * t, 0 * t, 0 * t]).T))
    frame = pd.DataFrame(columns)
    path.parent.mkdir(parents=True, exist_ok=True)
    frame.to_feather(path) if path.suffix == ".feather" else frame.to_csv(path, index=False)
    return path


def _sensor_csv(t: np.ndarray, columns: dict[str, np.ndarray]) -> str:
    frame = pd.DataFrame({"time": T0_NS + np.round(t * 1e9).astype(np.int64), "seconds_elapsed": t, **columns})
    return frame.to_csv(index=False)


def write_sensor_logger(path: Path, platform: str = "ios", seconds: float = 30.0, standardised: bool = False,
                        gyro_rate_hz: float = 200.0, rate_hz: float = 100.0, magnetometer: bool = True,
                        gap: tuple[float, float] | None = None) -> Path:
    """A Sensor Logger zip export (``path`` ending in .zip) or folder: iOS writes Accelerometer.csv
    (without gravity) and Gravity.csv, Android TotalAcceleration.csv; the gyroscope at
    ``gyro_rate_hz``; ``gap`` (s from the start) removes the gyroscope's samples in that span."""
    sign = 1.0 if platform == "android" or standardised else -1.0
    files = {}
    t_acc = clock(seconds, rate_hz, seed=2)
    s = motion(t_acc)

    def xyz(v):  # Sensor Logger writes z, y, x
        return {"z": v[:, 2], "y": v[:, 1], "x": v[:, 0]}

    if platform == "android":
        files["TotalAcceleration.csv"] = _sensor_csv(t_acc, xyz(sign * s["acc"]))
    else:
        files["Accelerometer.csv"] = _sensor_csv(t_acc, xyz(np.zeros_like(s["acc"])))
        t_grav = clock(seconds, rate_hz, seed=3, offset_s=0.003)
        files["Gravity.csv"] = _sensor_csv(t_grav, xyz(sign * motion(t_grav)["acc"]))
    t_gyr = clock(seconds, gyro_rate_hz, seed=4, offset_s=0.001)
    if gap is not None:
        t_gyr = t_gyr[(t_gyr < gap[0]) | (t_gyr > gap[1])]
    files["Gyroscope.csv"] = _sensor_csv(t_gyr, xyz(motion(t_gyr)["gyr"]))
    if magnetometer:
        t_mag = clock(seconds, rate_hz, seed=5, offset_s=0.002)
        files["Magnetometer.csv"] = _sensor_csv(t_mag, xyz(motion(t_mag)["mag"]))
    t_q = clock(seconds, rate_hz, seed=6)
    q = motion(t_q)["q"]
    rot = orientation(t_q).as_euler("zxy")
    files["Orientation.csv"] = _sensor_csv(t_q, {"yaw": rot[:, 0], "qx": q[:, 1], "qz": q[:, 3], "roll": rot[:, 2],
                                                 "qw": q[:, 0], "qy": q[:, 2], "pitch": rot[:, 1]})
    files["Metadata.csv"] = ("version,device name,recording epoch time,recording time,recording timezone,platform,"
                             "appVersion,device id,sensors,sampleRateMs,standardisation,platform version\n"
                             f"3,Test phone,{T0_NS // 1_000_000},2023-11-14_22-13-20,UTC,{platform},1.40,test,"
                             f"Accelerometer|Gyroscope|Magnetometer|Orientation,10|5|10|10,"
                             f"{str(standardised).lower()},17\n")
    if path.suffix == ".zip":
        path.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(path, "w") as archive:
            for name, text in files.items():
                archive.writestr(name, text)
    else:
        path.mkdir(parents=True, exist_ok=True)
        for name, text in files.items():
            (path / name).write_text(text)
    return path
