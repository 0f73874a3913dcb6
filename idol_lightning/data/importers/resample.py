"""From per-sensor streams, as phones record them, to canonical 100-Hz trajectories (docs/own_recordings.md).

Each importer turns its file into :class:`Stream` objects in canonical units and the phone frame
(``acc`` specific force m/s², ``gyr`` rad/s, ``mag`` µT, ``q_api`` / ``q_gt`` device → world scalar
first, ``p_gt`` m) and hands them to :func:`streams_to_trajectories`, which

1. checks each stream's clock (finite, not going backwards: the IDOL reader's messages; exact
   duplicate timestamps, which phone loggers write, are dropped with a note) and its rate: a stream
   slower than the nominal rate (``ValidationConfig.rate_hz``, 100 Hz) within its tolerance is an
   error (upsampling cannot restore what was not recorded);
2. resamples every stream onto one grid at the nominal rate over the span all streams cover:
   linear interpolation (quaternions: spherical, ``scipy.spatial.transform.Slerp``) for streams up
   to :data:`BOX_AVERAGE_ABOVE` × the nominal rate, the mean over each grid sample's period
   (``[t − T/2, t + T/2]`` of the linear interpolant: an anti-alias box filter) for faster ones;
   grid samples inside a gap of a stream (a step longer than
   :data:`~idol_lightning.data.validation.GAP_FACTOR` × its median period) are left missing;
3. checks that the units are plausible (:func:`check_units`: an accelerometer in g declared as m/s²
   and the like is an error naming the file, the sensor and the setting to change);
4. runs :func:`~idol_lightning.data.validation.validate_and_repair`, the IDOL reader's checks and
   repairs: short gaps are interpolated, long ones fail (``long_gap="error"``) or cut the recording
   (``"split"``); the row numbers it reports count grid samples.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping, Optional

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from idol_lightning.data.idol_layout import STANDARD_GRAVITY
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.data.validation import GAP_FACTOR, DataError, ValidationConfig, validate_and_repair

log = logging.getLogger(__name__)

SIGNALS = ("acc", "gyr", "mag", "q_api", "q_gt", "p_gt")  # canonical names (Trajectory fields)
REQUIRED = ("acc", "gyr")
QUATERNIONS = ("q_api", "q_gt")
KEEP_NAN = ("q_gt", "p_gt")  # ground truth may be lost for a while (optical tracking): kept NaN
#: streams faster than this many times the nominal rate are box-averaged onto the grid.
BOX_AVERAGE_ABOVE = 1.5
_WHAT = {"acc": "accelerometer", "gyr": "gyroscope", "mag": "magnetometer", "q_api": "phone orientation",
         "q_gt": "ground-truth orientation", "p_gt": "ground-truth position"}


@dataclass
class Stream:
    """One sensor's samples: ``t (M,)`` s (any clock shared by the recording's streams) and
    ``values (M, k)`` in canonical units and frames; ``source`` names its file (for messages)."""

    t: np.ndarray
    values: np.ndarray
    source: str = ""


def _clean_clock(path: Path, name: str, stream: Stream, notes: list[str]) -> Stream:
    """Rows with non-finite values dropped, exact duplicate timestamps dropped (noted); non-finite or
    backward timestamps raise the IDOL reader's errors."""
    t, values = np.asarray(stream.t, dtype=np.float64), np.asarray(stream.values, dtype=np.float64)
    where = f"{stream.source or _WHAT[name]}: "
    if len(t) == 0:
        raise DataError(path, f"{where}empty (no rows)")
    finite = np.isfinite(t)
    if not finite.all():
        row = int(np.flatnonzero(~finite)[0])
        raise DataError(path, f"{where}{int((~finite).sum())} non-finite timestamps (first at row {row})")
    dt = np.diff(t)
    if (dt < 0).any():
        row = int(np.flatnonzero(dt < 0)[0]) + 1
        raise DataError(path, f"{where}timestamps are not monotonic: {int((dt < 0).sum())} backward steps, first at "
                              f"row {row} (t={t[row]:.6f} s after t={t[row - 1]:.6f} s)")
    duplicate = np.concatenate([[False], dt == 0])
    if duplicate.any():
        notes.append(f"{_WHAT[name]}: dropped {int(duplicate.sum())} rows repeating the previous timestamp")
    keep = ~duplicate & np.isfinite(values).all(axis=1)
    if keep.sum() < 2:
        raise DataError(path, f"{where}fewer than two samples with finite values; a recording needs at least two")
    return Stream(t[keep], values[keep], stream.source)


def _box_average(t: np.ndarray, x: np.ndarray, grid: np.ndarray, period: float) -> np.ndarray:
    """Mean of the linear interpolant of ``x (M, k)`` over ``[g − period/2, g + period/2]`` per grid time."""
    area = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t)[:, None], 0)])

    def integral(s: np.ndarray) -> np.ndarray:  # ∫ from t[0] to s of the interpolant (s within [t0, t_end])
        s = np.clip(s, t[0], t[-1])
        k = np.clip(np.searchsorted(t, s, side="right") - 1, 0, len(t) - 2)
        h = (s - t[k])[:, None]
        slope = (x[k + 1] - x[k]) / (t[k + 1] - t[k])[:, None]
        return area[k] + x[k] * h + 0.5 * slope * h ** 2

    lo, hi = np.clip(grid - period / 2, t[0], t[-1]), np.clip(grid + period / 2, t[0], t[-1])
    return (integral(hi) - integral(lo)) / np.maximum(hi - lo, 1e-12)[:, None]


def _resample(name: str, stream: Stream, grid: np.ndarray, period: float) -> np.ndarray:
    """``stream`` on ``grid`` (see the module docstring), NaN inside its gaps."""
    t, x = stream.t, stream.values
    source_period = float(np.median(np.diff(t)))
    if name in QUATERNIONS:
        rotations = Rotation.from_quat(x[:, [1, 2, 3, 0]])
        out = Slerp(t, rotations)(np.clip(grid, t[0], t[-1])).as_quat()[:, [3, 0, 1, 2]]
    elif source_period < period / BOX_AVERAGE_ABOVE:
        out = _box_average(t, x, grid, period)
    else:
        out = np.stack([np.interp(grid, t, x[:, j]) for j in range(x.shape[1])], axis=1)
    steps = np.diff(t)
    for k in np.flatnonzero(steps > GAP_FACTOR * source_period):  # grid samples strictly inside a gap
        out[(grid > t[k]) & (grid < t[k + 1])] = np.nan
    return out


def check_units(path: Path, signals: Mapping[str, np.ndarray], declared: Mapping[str, str]) -> None:
    """Fail when a sensor's magnitude contradicts its declared unit (``declared``: ``acc`` →
    ``m/s2`` | ``g``, ``gyr`` → ``rad/s`` | ``deg/s``, ``mag`` → ``uT``), on canonical values.

    Accelerometer: the median ``|a|`` of a phone carried by a walker is about g; near 1 m/s² it was
    recorded in g, near 96 "m/s²" (declared g) in m/s², below 3 m/s² it is the acceleration without
    gravity. Gyroscope: a 99th-percentile rate above 35 rad/s (2000 °/s) is deg/s. Magnetometer:
    a median ``|m|`` above 2000 µT is nT, below 2 µT gauss. The accelerometer's sign is checked
    against the phone orientation when there is one (:func:`check_acc_sign`).
    """
    acc = signals["acc"]
    a = float(np.nanmedian(np.linalg.norm(acc, axis=1)))
    unit = declared.get("acc", "m/s2")
    if unit == "m/s2" and 0.5 < a < 2.0:
        raise DataError(path, f"accelerometer: median |a| = {a:.2f} m/s², which looks like g (1 g = "
                              f"{STANDARD_GRAVITY} m/s²) although m/s² was declared; declare acc_unit: g")
    if unit == "g" and 0.5 * STANDARD_GRAVITY ** 2 < a < 2.0 * STANDARD_GRAVITY ** 2:
        raise DataError(path, f"accelerometer: median |a| = {a / STANDARD_GRAVITY:.2f} g, which looks like m/s² "
                              f"although g was declared; declare acc_unit: m/s2")
    if a < 3.0:
        raise DataError(path, f"accelerometer: median |a| = {a:.2f} m/s², far below g: this looks like the "
                              f"acceleration without gravity (linear / user acceleration); the models take the "
                              f"total specific force (Sensor Logger: TotalAcceleration.csv, or Accelerometer.csv "
                              f"with Gravity.csv)")
    if not 5.0 < a < 20.0:
        log.warning("%s: accelerometer median |a| = %.2f m/s², far from g = %.2f m/s²: check acc_unit", path, a,
                    STANDARD_GRAVITY)
    w = float(np.nanpercentile(np.linalg.norm(signals["gyr"], axis=1), 99))
    if declared.get("gyr", "rad/s") == "rad/s" and w > 35.0:
        raise DataError(path, f"gyroscope: 99th-percentile rate {w:.1f} rad/s ({np.degrees(w):.0f} °/s) is beyond "
                              f"what phones measure; this looks like deg/s although rad/s was declared; declare "
                              f"gyr_unit: deg/s")
    if signals.get("mag") is not None:
        m = float(np.nanmedian(np.linalg.norm(signals["mag"], axis=1)))
        if m > 2000.0:
            raise DataError(path, f"magnetometer: median |m| = {m:.0f} µT, which looks like nT (the Earth's field "
                                  f"is 22-67 µT); give it in µT")
        if m < 2.0:
            raise DataError(path, f"magnetometer: median |m| = {m:.3g} µT, which looks like gauss (1 G = 100 µT) "
                                  f"or tesla; give it in µT")


def check_acc_sign(path: Path, acc: np.ndarray, q: np.ndarray) -> None:
    """Warn when the specific force ``acc (N, 3)`` m/s² rotated into the world frame by the phone's
    orientation ``q (N, 4)`` points down (median vertical below −5 m/s²): the sign convention is
    likely reversed (CoreMotion's accelerometer reads −1 g upwards)."""
    finite = np.isfinite(acc).all(axis=1) & np.isfinite(q).all(axis=1)
    if not finite.any():
        return
    up = Rotation.from_quat(q[finite][:, [1, 2, 3, 0]]).apply(acc[finite])[:, 2]
    vertical = float(np.median(up))
    if vertical < -5.0:
        log.warning("%s: the accelerometer rotated by the phone's orientation points down (median %.1f m/s² on "
                    "the vertical, specific force is +%.1f at rest): its sign looks reversed (acc_sign)", path,
                    vertical, STANDARD_GRAVITY)


def streams_to_trajectories(path: Path, streams: Mapping[str, Optional[Stream]], meta: TrajectoryMeta,
                            declared: Mapping[str, str], cfg: Optional[ValidationConfig] = None,
                            notes: Optional[list[str]] = None) -> list[Trajectory]:
    """Canonical trajectories (normally one; several when ``cfg.long_gap="split"`` cut it) from the
    recording's ``streams`` (names of :data:`SIGNALS`; ``acc`` and ``gyr`` required, the others may
    be None). A missing magnetometer gives ``mag`` all NaN (the predictor says whether the model needs
    one). ``declared``: the units the streams were converted from (:func:`check_units`)."""
    path = Path(path)
    cfg = cfg or ValidationConfig()
    notes = list(notes or [])
    present = {name: s for name, s in streams.items() if s is not None}
    for name in REQUIRED:
        if name not in present:
            raise DataError(path, f"no {_WHAT[name]} readings; a recording needs an accelerometer and a gyroscope")
    present = {name: _clean_clock(path, name, s, notes) for name, s in present.items()}
    for name, s in present.items():
        rate = 1.0 / float(np.median(np.diff(s.t)))
        if rate < cfg.rate_hz * (1.0 - cfg.rate_tolerance) and name not in KEEP_NAN:
            raise DataError(path, f"{s.source or _WHAT[name]}: sample rate {rate:.3g} Hz is far from the expected "
                                  f"{cfg.rate_hz:g} Hz (tolerance ±{100 * cfg.rate_tolerance:.0f}%); faster recordings "
                                  f"are resampled, slower ones cannot be: record at {cfg.rate_hz:g} Hz or more")
    start = max(s.t[0] for s in present.values())
    stop = min(s.t[-1] for s in present.values())
    period = 1.0 / cfg.rate_hz
    if stop - start < period:
        raise DataError(path, f"the sensors' recordings do not overlap in time (common span {stop - start:.3f} s)")
    grid = start + period * np.arange(int(np.floor((stop - start) / period + 1e-9)) + 1)
    signals = {name: _resample(name, s, grid, period) for name, s in present.items()}
    check_units(path, signals, declared)
    if "q_api" in signals:
        check_acc_sign(path, signals["acc"], signals["q_api"])
    segments = validate_and_repair(path, grid, signals, cfg, quaternions=[q for q in QUATERNIONS if q in signals],
                                   keep_nan=[k for k in KEEP_NAN if k in signals])
    trajectories = []
    for k, seg in enumerate(segments):
        s = seg.signals
        part = meta if len(segments) == 1 else replace(meta, name=f"{meta.name}#{k}")
        mag = s.get("mag")
        trajectories.append(Trajectory(t=seg.t, acc=s["acc"], gyr=s["gyr"],
                                       mag=np.full((len(seg.t), 3), np.nan) if mag is None else mag, meta=part,
                                       q_gt=s.get("q_gt"), p_gt=s.get("p_gt"), q_api=s.get("q_api"),
                                       repairs=notes + seg.repairs))
    return trajectories


def has_magnetometer(traj: Trajectory) -> bool:
    """Whether ``traj`` has magnetometer readings (importers give all-NaN ``mag`` without one)."""
    return bool(np.isfinite(traj.mag).any())
