"""A plain table of phone readings (CSV or feather) with a documented column mapping (docs/own_recordings.md).

One row per time stamp; the sensors may share rows or fill their own (empty cells are missing
values: each sensor keeps its own rows with finite values). :class:`ColumnMapping` names the columns
and their units; the defaults are::

    time                     time_unit: s | ms | ns  (any clock; Unix epoch seconds as in IDOL)
    acc_x acc_y acc_z        acc_unit: m/s2 | g, acc_sign: +1 (specific force: +g on the axis that
                             points up at rest, Android's convention) or -1 (CoreMotion's: -1 g up)
    gyr_x gyr_y gyr_z        gyr_unit: rad/s | deg/s, right-handed about the same axes
    mag_x mag_y mag_z        µT, raw or calibrated (optional: leave the columns out)
    q_w q_x q_y q_z          the phone's own orientation, device → world (optional; orientation_order
                             wxyz or xyzw)
    gt_q_w gt_q_x gt_q_y gt_q_z, gt_x gt_y gt_z
                             ground truth (optional): orientation device → world, position m; with it
                             the recording can be scored and, imported to the IDOL layout, trained on

All axes are the phone's (x right, y up the screen, z out of it on both iOS and Android). A mapping
file (JSON or YAML) sets any of these keys; :data:`IDOL_PHONE` reads the phone columns of an
IDOL-layout file that has no ground truth.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Optional

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from idol_lightning.config_schema import ConfigError
from idol_lightning.data import idol_layout as L
from idol_lightning.data.importers.resample import Stream, streams_to_trajectories
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.data.validation import DataError, ValidationConfig, check_columns, read_feather_table

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "ns": 1e-9}
ACC_UNITS = {"m/s2": 1.0, "g": L.STANDARD_GRAVITY}
GYR_UNITS = {"rad/s": 1.0, "deg/s": np.pi / 180.0}
ORIENTATION_ORDERS = ("wxyz", "xyzw")
DATASET = "phone"  # TrajectoryMeta.dataset of imported recordings


@dataclass(frozen=True)
class ColumnMapping:
    """Which columns hold what, in which units (module docstring). ``mag``, ``orientation``,
    ``gt_orientation`` and ``gt_position`` are optional: used when all their columns are there."""

    time: str = "time"
    time_unit: str = "s"
    acc: tuple[str, ...] = ("acc_x", "acc_y", "acc_z")
    acc_unit: str = "m/s2"
    acc_sign: float = 1.0
    gyr: tuple[str, ...] = ("gyr_x", "gyr_y", "gyr_z")
    gyr_unit: str = "rad/s"
    mag: Optional[tuple[str, ...]] = ("mag_x", "mag_y", "mag_z")
    orientation: Optional[tuple[str, ...]] = ("q_w", "q_x", "q_y", "q_z")
    orientation_order: str = "wxyz"
    gt_orientation: Optional[tuple[str, ...]] = ("gt_q_w", "gt_q_x", "gt_q_y", "gt_q_z")
    gt_position: Optional[tuple[str, ...]] = ("gt_x", "gt_y", "gt_z")

    def __post_init__(self) -> None:
        for name in ("acc", "gyr", "mag", "orientation", "gt_orientation", "gt_position"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(str(v) for v in value))
        problems = []
        for name, choices in (("time_unit", TIME_UNITS), ("acc_unit", ACC_UNITS), ("gyr_unit", GYR_UNITS),
                              ("orientation_order", ORIENTATION_ORDERS)):
            if getattr(self, name) not in choices:
                problems.append(f"{name}={getattr(self, name)!r} is none of {list(choices)}")
        if self.acc_sign not in (1.0, -1.0):
            problems.append(f"acc_sign={self.acc_sign!r} must be +1 (specific force) or -1 (CoreMotion)")
        for name, size in (("acc", 3), ("gyr", 3), ("mag", 3), ("orientation", 4), ("gt_orientation", 4),
                           ("gt_position", 3)):
            value = getattr(self, name)
            if value is not None and len(value) != size:
                problems.append(f"{name} needs {size} columns, got {list(value)}")
        if problems:
            raise ConfigError(f"column mapping: {'; '.join(problems)}")

    @classmethod
    def from_file(cls, path: Path) -> "ColumnMapping":
        """From a JSON or YAML file of mapping keys (the others keep their defaults)."""
        from omegaconf import OmegaConf

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: column mapping file not found")
        try:
            options = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
        except Exception as err:  # YAML/JSON syntax errors of any kind
            raise ConfigError(f"{path}: not a readable JSON/YAML mapping ({err})") from None
        if not isinstance(options, dict):
            raise ConfigError(f"{path}: expected a mapping of keys, e.g. {{\"acc_unit\": \"g\"}}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(f"{path}: unknown mapping keys {unknown}; accepted: {sorted(known)}")
        try:
            return cls(**options)
        except ConfigError as err:
            raise ConfigError(f"{path}: {err}") from None


#: The phone columns of an IDOL-layout file (no ground truth read: idol_reader reads files that have it).
IDOL_PHONE = ColumnMapping(time=L.TIMESTAMP, acc=tuple(L.PHONE_ACC), acc_unit="g", acc_sign=L.ACC_SIGN_COREMOTION,
                           gyr=tuple(L.PHONE_GYR), mag=tuple(L.PHONE_MAG), orientation=tuple(L.API_ORIENT),
                           gt_orientation=None, gt_position=None)


def read_table(path: Path) -> pa.Table:
    """A CSV (``.csv``, ``.txt``) or feather file as an Arrow table; unreadable files raise :class:`DataError`."""
    path = Path(path)
    if path.suffix.lower() in (".csv", ".txt"):
        if not path.is_file():
            raise DataError(path, "file not found")
        try:
            return pacsv.read_csv(path)
        except (pa.ArrowException, OSError) as err:
            raise DataError(path, f"not a readable CSV file: {err}") from err
    return read_feather_table(path)


def _numbers(path: Path, table: pa.Table, columns: tuple[str, ...]) -> np.ndarray:
    try:
        return np.column_stack([table.column(c).to_numpy(zero_copy_only=False).astype(np.float64) for c in columns])
    except (TypeError, ValueError, pa.ArrowException) as err:
        raise DataError(path, f"non-numeric columns (expected numbers) among {list(columns)}: {err}") from err


def read_phone_table(path: Path, mapping: Optional[ColumnMapping] = None, meta: Optional[TrajectoryMeta] = None,
                     cfg: Optional[ValidationConfig] = None) -> list[Trajectory]:
    """Canonical trajectories (normally one) of the table at ``path`` read with ``mapping``
    (None: :data:`IDOL_PHONE` for a table with IDOL's phone columns, else the defaults).

    ``meta`` defaults to a ``phone`` recording named after the file's stem, without building or split.
    """
    path = Path(path)
    table = read_table(path)
    names = table.column_names
    if mapping is None:
        mapping = IDOL_PHONE if {IDOL_PHONE.time, *IDOL_PHONE.acc} <= set(names) else ColumnMapping()
    check_columns(path, names, [mapping.time, *mapping.acc, *mapping.gyr])
    for group in ("mag", "orientation", "gt_orientation", "gt_position"):
        columns = getattr(mapping, group)
        if columns and any(c in names for c in columns):
            check_columns(path, names, columns, where=f"{group}: ")
    t = _numbers(path, table, (mapping.time,))[:, 0] * TIME_UNITS[mapping.time_unit]

    def stream(group: str, scale: float = 1.0) -> Optional[Stream]:
        columns = getattr(mapping, group)
        if not columns or not all(c in names for c in columns):
            return None
        values = _numbers(path, table, columns) * scale
        return Stream(t, values, f"columns {', '.join(columns)}")

    streams = {"acc": stream("acc", mapping.acc_sign * ACC_UNITS[mapping.acc_unit]),
               "gyr": stream("gyr", GYR_UNITS[mapping.gyr_unit]), "mag": stream("mag"),
               "q_api": stream("orientation"), "q_gt": stream("gt_orientation"), "p_gt": stream("gt_position")}
    if streams["q_api"] is not None and mapping.orientation_order == "xyzw":
        streams["q_api"] = replace(streams["q_api"], values=streams["q_api"].values[:, [3, 0, 1, 2]])
    meta = meta or TrajectoryMeta(name=path.stem, dataset=DATASET, source=path)
    return streams_to_trajectories(path, streams, meta, {"acc": mapping.acc_unit, "gyr": mapping.gyr_unit}, cfg)
