"""Sensor Logger (Kelvin Choi, iOS and Android) zip/CSV exports (docs/own_recordings.md).

The format, from the app's public documentation (github.com/tszheichoi/awesome-sensor-logger:
README "Understanding Timestamps" and "Accessing Recording Metadata", UNITS.md, COORDINATES.md,
CROSSPLATFORM.md; the "Standardise Units & Frames" setting exists since app version 1.29): a zip
(or its unpacked folder) with one CSV per sensor, each with ``time`` (ns since the Unix epoch, the
clock used here) and ``seconds_elapsed`` (s since the start) and the sensor's columns, and
``Metadata.csv`` (``platform``: ios | android; ``standardisation``: true | false where exported).
Read here:

- acceleration, m/s²: ``TotalAcceleration.csv`` (with gravity; Android) if present, else
  ``Accelerometer.csv`` (without gravity) + ``Gravity.csv``, resampled onto the accelerometer's
  times and added. Android's sign is the specific force's (flat on a table: +z); iOS's is the
  opposite (−z), unless "Standardise Units & Frames" was on (then Android's): the sign is taken
  from ``Metadata.csv`` or given (``platform``, ``standardised``).
- ``Gyroscope.csv`` ``x y z`` rad/s (the same on both platforms);
- ``MagnetometerUncalibrated.csv`` if present (raw, as IDOL's), else ``Magnetometer.csv``, µT;
- ``Orientation.csv`` ``qw qx qy qz`` (optional): the phone's own orientation, device → the app's
  reference frame (iOS: x to true north, z up; Android: magnetic north), kept as ``q_api``.

Axes are the phone's (x right, y up the screen, z out of it) on both platforms.
"""
from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from idol_lightning.data.importers.resample import Stream, streams_to_trajectories
from idol_lightning.data.importers.table import DATASET
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.data.validation import DataError, ValidationConfig, check_columns

PLATFORMS = ("ios", "android")
METADATA = "Metadata.csv"
XYZ = ("x", "y", "z")
#: The files that make a folder or zip a Sensor Logger export.
MARKERS = ("Gyroscope.csv", "TotalAcceleration.csv", "Accelerometer.csv")


@dataclass(frozen=True)
class SensorLoggerOptions:
    """Settings the export may not record: ``platform`` (``ios`` | ``android``) and ``standardised``
    (the app's "Standardise Units & Frames"); None: from ``Metadata.csv``."""

    platform: Optional[str] = None
    standardised: Optional[bool] = None

    def __post_init__(self) -> None:
        if self.platform is not None and self.platform not in PLATFORMS:
            raise ValueError(f"Sensor Logger platform must be one of {PLATFORMS}, got {self.platform!r}")


class _Export:
    """The CSV files of a zip or a folder, by base name."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            self.files = {p.name: p for p in self.path.rglob("*.csv")}
        elif zipfile.is_zipfile(self.path):
            with zipfile.ZipFile(self.path) as archive:
                self.files = {Path(n).name: n for n in archive.namelist() if n.lower().endswith(".csv")}
        elif not self.path.exists():
            raise DataError(self.path, "file not found")
        else:
            raise DataError(self.path, "neither a Sensor Logger zip export nor its unpacked folder")

    def has(self, name: str) -> bool:
        return name in self.files

    def table(self, name: str) -> pa.Table:
        where = self.path / name
        try:
            if self.path.is_dir():
                return pacsv.read_csv(self.files[name])
            with zipfile.ZipFile(self.path) as archive:
                return pacsv.read_csv(io.BytesIO(archive.read(self.files[name])))
        except (pa.ArrowException, OSError, zipfile.BadZipFile) as err:
            raise DataError(where, f"not a readable CSV file: {err}") from err


def is_sensor_logger(path: Path) -> bool:
    """Whether ``path`` (a zip or a folder) looks like a Sensor Logger export."""
    path = Path(path)
    if not (path.is_dir() or (path.is_file() and zipfile.is_zipfile(path))):
        return False
    try:
        export = _Export(path)
    except DataError:
        return False
    return any(export.has(m) for m in MARKERS)


def _stream(export: _Export, name: str, columns: tuple[str, ...], scale: float = 1.0) -> Stream:
    table = export.table(name)
    where = export.path / name
    check_columns(where, table.column_names, ["time", *columns])
    try:
        t_ns = table.column("time").to_numpy(zero_copy_only=False).astype(np.int64)
        values = np.column_stack([table.column(c).to_numpy(zero_copy_only=False).astype(np.float64)
                                  for c in columns])
    except (TypeError, ValueError, pa.ArrowException) as err:
        raise DataError(where, f"non-numeric columns (expected numbers): {err}") from err
    if len(t_ns) == 0:
        raise DataError(where, "empty file (no rows)")
    # ns → s without losing the sub-microsecond part: whole seconds, then the remainder
    t = (t_ns // 1_000_000_000).astype(np.float64) + (t_ns % 1_000_000_000) * 1e-9
    return Stream(t, values * scale, name)


def _metadata(export: _Export) -> dict[str, str]:
    if not export.has(METADATA):
        return {}
    table = export.table(METADATA)
    if table.num_rows == 0:
        return {}
    return {c.strip().lower(): str(table.column(c)[0].as_py()).strip().lower() for c in table.column_names}


def _acc_sign(export: _Export, options: SensorLoggerOptions) -> tuple[float, str]:
    """+1 when the acceleration is the specific force (Android, or standardised), −1 for iOS's own sign."""
    meta = _metadata(export)
    platform = options.platform or meta.get("platform")
    if platform not in PLATFORMS:
        raise DataError(export.path / METADATA, f"cannot tell whether the recording is from iOS or Android "
                                                f"(platform: {platform!r}); their accelerometer signs differ: "
                                                f"give the platform (--platform ios|android)")
    standardised = options.standardised
    if standardised is None:
        standardised = meta.get("standardisation") == "true"
    sign = 1.0 if platform == "android" or standardised else -1.0
    return sign, f"{platform}, {'standardised' if standardised else 'native'} frames"


def read_sensor_logger(path: Path, options: SensorLoggerOptions = SensorLoggerOptions(),
                       meta: Optional[TrajectoryMeta] = None,
                       cfg: Optional[ValidationConfig] = None) -> list[Trajectory]:
    """Canonical trajectories (normally one) of the Sensor Logger export at ``path`` (zip or folder).

    ``meta`` defaults to a ``phone`` recording named after the export.
    """
    export = _Export(path)
    sign, how = _acc_sign(export, options)
    if export.has("TotalAcceleration.csv"):
        acc = _stream(export, "TotalAcceleration.csv", XYZ, sign)
    elif export.has("Accelerometer.csv") and export.has("Gravity.csv"):
        user = _stream(export, "Accelerometer.csv", XYZ, sign)
        gravity = _stream(export, "Gravity.csv", XYZ, sign)
        inside = (user.t >= gravity.t[0]) & (user.t <= gravity.t[-1])
        total = user.values[inside] + np.stack([np.interp(user.t[inside], gravity.t, gravity.values[:, j])
                                                for j in range(3)], axis=1)
        acc = Stream(user.t[inside], total, "Accelerometer.csv + Gravity.csv")
    elif export.has("Accelerometer.csv"):
        raise DataError(export.path, "Accelerometer.csv is the acceleration without gravity and the export has "
                                     "neither TotalAcceleration.csv nor Gravity.csv to restore it; record with "
                                     "the Gravity sensor on")
    else:
        raise DataError(export.path, f"no accelerometer file (TotalAcceleration.csv, or Accelerometer.csv with "
                                     f"Gravity.csv); files: {', '.join(sorted(export.files)) or 'none'}")
    if not export.has("Gyroscope.csv"):
        raise DataError(export.path, f"no Gyroscope.csv; files: {', '.join(sorted(export.files))}")
    mag_file = next((f for f in ("MagnetometerUncalibrated.csv", "Magnetometer.csv") if export.has(f)), None)
    streams = {"acc": acc, "gyr": _stream(export, "Gyroscope.csv", XYZ),
               "mag": _stream(export, mag_file, XYZ) if mag_file else None,
               "q_api": _stream(export, "Orientation.csv", ("qw", "qx", "qy", "qz"))
               if export.has("Orientation.csv") else None}
    name = export.path.stem if export.path.is_file() else export.path.name
    meta = meta or TrajectoryMeta(name=name, dataset=DATASET, source=export.path)
    return streams_to_trajectories(export.path, streams, meta, {"acc": "m/s2", "gyr": "rad/s"}, cfg,
                                   [f"Sensor Logger export ({how}: accelerometer sign {sign:+.0f})"])
