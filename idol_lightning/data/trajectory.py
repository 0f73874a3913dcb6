"""The canonical trajectory every reader produces and everything downstream consumes (docs/data.md).

Frames and units: ``acc`` is specific force (m/s², about +9.81 on the axis pointing up when still),
``gyr`` rad/s and ``mag`` µT, all in the device (phone) frame. ``q_gt``/``q_api`` map device →
world (scalar first); world is z up. ``p_gt`` in m in the world frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class TrajectoryMeta:
    """Where a trajectory comes from and how it may be used."""

    name: str  # unique within a dataset, e.g. "building1/known/12"
    dataset: str  # "idol", "sim", "broad"
    source: Path  # the file it was read from
    building: Optional[int] = None
    split: Optional[str] = None  # "train", "known", "unknown" (IDOL layout) or None
    subject: Optional[int] = None
    # Time span (s, same clock as ``t``) of the magnetometer calibration rotations, if known.
    calibration: Optional[tuple[float, float]] = None
    has_calibration: bool = False
    # The recording this file is a piece of (metadata ``source``); None: the file is a whole recording.
    recording: Optional[str] = None
    # Where the calibration rotations are when the metadata names only the end ("start" / "end").
    calibration_at: Optional[str] = None
    # The ground-truth world as read (IDOL reader): its tilt against gravity (deg), measured from
    # ``world_tilt_source`` ("stencilAcc" or "iphoneAcc"), and whether orientation and position were
    # rotated into a gravity-levelled world (``world_frame="levelled"``) or kept ("published").
    world_tilt_deg: Optional[float] = None
    world_tilt_source: Optional[str] = None
    world_frame: str = "published"
    # The frame the stored magnetometer was in ("body": as read; "world": rotated into the device
    # frame by the phone's own orientation).
    mag_frame: str = "body"


@dataclass
class Trajectory:
    """One recording in canonical frames and units. Arrays share the first dimension ``N``."""

    t: np.ndarray  # (N,) s, strictly increasing
    acc: np.ndarray  # (N, 3) m/s² specific force, device frame
    gyr: np.ndarray  # (N, 3) rad/s, device frame
    mag: np.ndarray  # (N, 3) µT, device frame, raw (uncalibrated)
    meta: TrajectoryMeta
    q_gt: Optional[np.ndarray] = None  # (N, 4) device → world
    p_gt: Optional[np.ndarray] = None  # (N, 3) m, world
    q_api: Optional[np.ndarray] = None  # (N, 4) device → the API's own world frame
    mask: Optional[np.ndarray] = None  # (N,) bool, samples to score (BROAD ``movement``)
    repairs: list[str] = field(default_factory=list)  # human-readable notes of repaired defects

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("acc", "gyr", "mag", "q_gt", "p_gt", "q_api", "mask"):
            value = getattr(self, name)
            if value is not None and len(value) != n:
                raise ValueError(f"{self.meta.source}: '{name}' has {len(value)} rows, timestamps have {n}")

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """Length in s."""
        return float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0

    @property
    def rate(self) -> float:
        """Median sample rate in Hz."""
        return float(1.0 / np.median(np.diff(self.t))) if len(self.t) > 1 else float("nan")

    def slice(self, start: int, stop: int) -> "Trajectory":
        """Samples ``[start, stop)`` as views (no copy)."""
        def cut(a):
            return None if a is None else a[start:stop]

        return Trajectory(
            t=self.t[start:stop], acc=self.acc[start:stop], gyr=self.gyr[start:stop],
            mag=self.mag[start:stop], meta=self.meta, q_gt=cut(self.q_gt), p_gt=cut(self.p_gt),
            q_api=cut(self.q_api), mask=cut(self.mask), repairs=list(self.repairs),
        )
