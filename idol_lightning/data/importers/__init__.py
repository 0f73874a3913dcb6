"""Importers for what phones record: a plain CSV/feather table with a column mapping
(:mod:`~idol_lightning.data.importers.table`) and Sensor Logger exports
(:mod:`~idol_lightning.data.importers.sensor_logger`), resampled to 100 Hz and checked as the IDOL
reader checks (:mod:`~idol_lightning.data.importers.resample`); :mod:`~idol_lightning.data.importers.idol_writer`
writes them in the IDOL layout (``idol-data import``). docs/own_recordings.md describes the formats.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from idol_lightning.data.importers.resample import has_magnetometer
from idol_lightning.data.importers.sensor_logger import SensorLoggerOptions, is_sensor_logger, read_sensor_logger
from idol_lightning.data.importers.table import IDOL_PHONE, ColumnMapping, read_phone_table
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.data.validation import DataError, ValidationConfig

FORMATS = ("auto", "sensor_logger", "table")
TABLE_SUFFIXES = (".csv", ".txt", ".feather", ".arrow")


def detect_format(path: Path) -> str:
    """``sensor_logger`` for a Sensor Logger zip or folder, ``table`` for a CSV / feather file."""
    path = Path(path)
    if is_sensor_logger(path):
        return "sensor_logger"
    if path.is_file() and path.suffix.lower() in TABLE_SUFFIXES:
        return "table"
    if not path.exists():
        raise DataError(path, "file not found")
    raise DataError(path, f"not a recording this reads: a Sensor Logger zip or folder, or a table "
                          f"({', '.join(TABLE_SUFFIXES)})")


def read_recording(path: Path, fmt: str = "auto", mapping: Optional[ColumnMapping] = None,
                   options: SensorLoggerOptions = SensorLoggerOptions(), meta: Optional[TrajectoryMeta] = None,
                   cfg: Optional[ValidationConfig] = None) -> list[Trajectory]:
    """The canonical trajectories (normally one) of one phone recording at ``path``."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown recording format {fmt!r}; choose one of {FORMATS}")
    fmt = detect_format(path) if fmt == "auto" else fmt
    if fmt == "sensor_logger":
        return read_sensor_logger(path, options, meta, cfg)
    return read_phone_table(path, mapping, meta, cfg)


__all__ = ["FORMATS", "IDOL_PHONE", "ColumnMapping", "SensorLoggerOptions", "detect_format", "has_magnetometer",
           "read_phone_table", "read_recording", "read_sensor_logger"]
