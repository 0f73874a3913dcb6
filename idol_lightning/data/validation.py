"""Checks and repairs shared by the readers (docs/data.md).

Every reader turns its file into a time axis ``t`` (s) and a few named signal arrays (``(N, k)``) and
hands them to :func:`validate_and_repair`, which rejects what cannot be trusted with a
:class:`DataError` naming the file and the problem, repairs short defects (and says so in the
returned notes), and splits a recording at long defects when the policy asks for it.

Policy (:class:`ValidationConfig`): timestamps must be finite and strictly increasing at a median
rate within ``rate_tolerance`` of ``rate_hz``; gaps and NaN/inf runs up to ``max_gap_repair_s`` are
filled by linear interpolation in time (quaternions sign-aligned, then renormalised), longer ones
either fail (``long_gap="error"``) or cut the recording into pieces (``"split"``); pieces shorter
than ``min_length_s`` are dropped. Rows whose timestamp exactly repeats the previous one fail
(``repeated_timestamps="error"``) or are dropped with a note (``"drop"``, :func:`drop_repeated_timestamps`);
a timestamp earlier than the previous one always fails (reordering rows would scramble the signals). Quaternions must be non-zero and within ``1 ± quat_norm_tolerance``
of unit norm; they are renormalised.
"""
from __future__ import annotations

import difflib
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.feather as feather

from idol_lightning.geometry import normalize

# A step longer than this many median sample periods is a gap (samples are missing).
GAP_FACTOR = 1.5
# Quaternion norms below this are "zero" (no orientation at all).
ZERO_QUAT_NORM = 1e-6
# Renormalising quaternions whose norm is off by more than this is reported as a repair.
REPORTED_NORM_DEVIATION = 1e-3
LONG_GAP_POLICIES = ("error", "split")
REPEATED_TIMESTAMP_POLICIES = ("error", "drop")


class DataError(ValueError):
    """A data file (or folder) that cannot be used as it is. The message starts with the path."""

    def __init__(self, path: Path | str, problem: str):
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")


@dataclass
class ValidationConfig:
    """What the readers accept, repair, or reject."""

    rate_hz: float = 100.0  # nominal sample rate
    rate_tolerance: float = 0.2  # accepted relative deviation of the median rate from rate_hz
    max_gap_repair_s: float = 0.05  # gaps / NaN runs up to this long are interpolated
    long_gap: str = "error"  # longer ones: "error" (reject the file) or "split" (cut it there)
    min_length_s: float = 1.0  # shorter recordings (or pieces after a split) are not kept
    quat_norm_tolerance: float = 0.1  # |q| must lie in 1 ± this; then it is renormalised
    repeated_timestamps: str = "error"  # rows repeating the previous timestamp: "error" or "drop" them

    def __post_init__(self) -> None:
        if self.long_gap not in LONG_GAP_POLICIES:
            raise ValueError(f"long_gap must be one of {LONG_GAP_POLICIES}, got {self.long_gap!r}")
        if self.repeated_timestamps not in REPEATED_TIMESTAMP_POLICIES:
            raise ValueError(f"repeated_timestamps must be one of {REPEATED_TIMESTAMP_POLICIES}, "
                             f"got {self.repeated_timestamps!r}")
        if self.rate_hz <= 0 or self.rate_tolerance <= 0 or self.max_gap_repair_s < 0:
            raise ValueError("rate_hz and rate_tolerance must be positive, max_gap_repair_s non-negative")


@dataclass
class Segment:
    """A validated, repaired stretch of a recording: strictly increasing ``t`` and finite signals
    (except those the caller allowed to hold NaN)."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    repairs: list[str] = field(default_factory=list)


def read_feather_table(path: Path) -> pa.Table:
    """Read a feather (Arrow IPC) file, turning missing, empty, truncated or corrupt files into
    :class:`DataError`."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "file not found")
    if path.stat().st_size == 0:
        raise DataError(path, "empty file (0 bytes)")
    try:
        return feather.read_table(path)
    except (pa.ArrowException, OSError) as err:
        raise DataError(path, f"not a readable feather file (truncated or corrupt?): {err}") from err


def check_columns(path: Path, available: Iterable[str], required: Iterable[str], what: str = "column",
                  where: str = "") -> None:
    """Fail if any ``required`` name is missing from ``available``, suggesting close matches.
    ``where`` prefixes the message (e.g. "entry '12': ")."""
    available = list(available)
    missing = [name for name in required if name not in available]
    if not missing:
        return
    extra = [name for name in available if name not in set(required)]
    hints = []
    for name in missing:
        close = difflib.get_close_matches(name, extra, n=1, cutoff=0.6)
        if close:
            hints.append(f"'{close[0]}' (did you mean '{name}'?)")
    message = f"{where}missing {what}s: {', '.join(missing)}"
    if hints:
        message += f"; misnamed {what}s: {', '.join(hints)}"
    raise DataError(path, message)


def check_numeric(path: Path, dtypes: Mapping[str, np.dtype]) -> None:
    """Fail if any named column is not of an integer or floating-point type."""
    bad = [f"{name} ({np.dtype(dtype).name})" for name, dtype in dtypes.items() if np.dtype(dtype).kind not in "iuf"]
    if bad:
        raise DataError(path, f"non-numeric columns (expected numbers): {', '.join(bad)}")


def check_timestamps(path: Path, t: np.ndarray, cfg: ValidationConfig) -> float:
    """Check that ``t`` (s) is finite, strictly increasing and at the nominal rate; return the median
    sample period (s)."""
    n = len(t)
    if n == 0:
        raise DataError(path, "empty file (no rows)")
    if n < 2:
        raise DataError(path, "only one row; a recording needs at least two samples")
    finite = np.isfinite(t)
    if not finite.all():
        row = int(np.flatnonzero(~finite)[0])
        raise DataError(path, f"{int((~finite).sum())} non-finite timestamps (first at row {row})")
    dt = np.diff(t)
    for bad, what in ((dt < 0, "timestamps are not monotonic: {k} backward steps"),
                      (dt == 0, "duplicated timestamps: {k} rows repeat the previous timestamp")):
        if bad.any():
            row = int(np.flatnonzero(bad)[0]) + 1
            raise DataError(path, what.format(k=int(bad.sum()))
                            + f", first at row {row} (t={t[row]:.6f} s after t={t[row - 1]:.6f} s)")
    period = float(np.median(dt))
    rate = 1.0 / period
    if abs(rate / cfg.rate_hz - 1.0) > cfg.rate_tolerance:
        raise DataError(path, f"sample rate {rate:.3g} Hz is far from the expected {cfg.rate_hz:g} Hz "
                              f"(tolerance ±{100 * cfg.rate_tolerance:.0f}%)")
    return period


def drop_repeated_timestamps(t: np.ndarray, cfg: ValidationConfig) -> tuple[np.ndarray, list[str]]:
    """Rows to keep under ``cfg.repeated_timestamps``, and the note saying what was dropped.

    With ``"drop"``, a row whose timestamp equals the previous row's exactly is dropped (the first
    row of each run is kept); with ``"error"`` nothing is dropped here and :func:`check_timestamps`
    rejects the file. Backward steps are never touched.
    """
    t = np.asarray(t, dtype=np.float64)
    keep = np.ones(len(t), dtype=bool)
    if cfg.repeated_timestamps != "drop" or len(t) < 2:
        return keep, []
    keep[1:] = np.diff(t) != 0
    if keep.all():
        return keep, []
    first = int(np.flatnonzero(~keep)[0])
    return keep, [f"dropped {int((~keep).sum())} rows whose timestamp repeats the previous row's "
                  f"(first at file row {first}, t={t[first]:.6f} s)"]


def check_quaternions(path: Path, name: str, q: np.ndarray, cfg: ValidationConfig,
                      repairs: list[str]) -> np.ndarray:
    """Return ``q (N, 4)`` renormalised; fail on zero or far-from-unit rows. Non-finite rows pass
    through (they are handled as NaN runs)."""
    norm = np.linalg.norm(q, axis=-1)
    finite = np.isfinite(norm)
    zero = finite & (norm < ZERO_QUAT_NORM)
    if zero.any():
        row = int(np.flatnonzero(zero)[0])
        raise DataError(path, f"zero quaternion in {name}: {int(zero.sum())} rows, first at row {row}")
    off = finite & (np.abs(norm - 1.0) > cfg.quat_norm_tolerance)
    if off.any():
        row = int(np.flatnonzero(off)[0])
        raise DataError(path, f"{name} is not a unit quaternion: {int(off.sum())} rows with |q| outside "
                              f"1 ± {cfg.quat_norm_tolerance:g}, first at row {row} (|q| = {norm[row]:.4g})")
    deviation = np.abs(norm[finite] - 1.0)
    if deviation.size and deviation.max() > REPORTED_NORM_DEVIATION:
        repairs.append(f"{name}: renormalised {int((deviation > REPORTED_NORM_DEVIATION).sum())} quaternions "
                       f"(|q| off by up to {deviation.max():.3g})")
    return normalize(q)


def _runs(flags: np.ndarray, breaks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop indices of maximal runs of True in ``flags`` that do not cross a break
    (``breaks[i]`` separates rows ``i`` and ``i + 1``)."""
    prev = np.concatenate([[False], flags[:-1] & ~breaks])
    nxt = np.concatenate([flags[1:] & ~breaks, [False]])
    return np.flatnonzero(flags & ~prev), np.flatnonzero(flags & ~nxt) + 1


def _sign_continuous(q: np.ndarray) -> np.ndarray:
    """``q (M, 4)`` with signs flipped so that consecutive rows have non-negative dot products."""
    flips = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
    return q * sign[:, None]


def validate_and_repair(path: Path, t: np.ndarray, signals: Mapping[str, np.ndarray], cfg: ValidationConfig,
                        quaternions: Collection[str] = (), keep_nan: Collection[str] = (),
                        drop: np.ndarray | None = None) -> list[Segment]:
    """Validate one recording and return its usable segments (normally one).

    ``t (N,)`` s; ``signals`` name → ``(N, k)`` arrays; names in ``quaternions`` are ``(N, 4)``
    scalar-first quaternions; names in ``keep_nan`` may hold NaN (kept, not repaired, e.g. lost
    optical ground truth); ``drop (N,)`` marks rows removed on request (trimming), which cut the
    recording without being defects. Raises :class:`DataError` on anything it cannot repair.
    """
    path = Path(path)
    t = np.asarray(t, dtype=np.float64)
    period = check_timestamps(path, t, cfg)
    repairs: list[str] = []
    signals = {name: np.array(x, dtype=np.float64) for name, x in signals.items()}  # copies: repaired in place
    for name in quaternions:
        signals[name] = check_quaternions(path, name, signals[name], cfg, repairs)
    drop = np.zeros(len(t), dtype=bool) if drop is None else np.asarray(drop, dtype=bool)
    max_missing = round(cfg.max_gap_repair_s / period)
    t0 = t[0]
    file_row = np.arange(len(t))  # row in the file; -1 for samples inserted into gaps

    # Gaps: short ones become NaN rows on the time grid (filled below), long ones break the recording.
    dt = np.diff(t)
    gap = (dt > GAP_FACTOR * period) & ~drop[:-1] & ~drop[1:]
    missing = np.rint(dt / period).astype(np.int64) - 1
    long_gap = gap & (missing > max_missing)
    if long_gap.any() and cfg.long_gap == "error":
        row = int(np.flatnonzero(long_gap)[0])
        raise DataError(path, f"gap of {dt[row]:.3f} s ({missing[row]} missing samples) after row {row} "
                              f"(t=+{t[row] - t0:.2f} s); gaps up to {cfg.max_gap_repair_s:g} s are repaired "
                              f"(long_gap='split' cuts the recording there instead)")
    for row in np.flatnonzero(long_gap):
        repairs.append(f"split at a {dt[row]:.3f} s gap (t=+{t[row] - t0:.2f} s)")
    short_gap = np.flatnonzero(gap & ~long_gap)
    if short_gap.size:
        k = missing[short_gap]
        positions = np.repeat(short_gap + 1, k)
        within = np.concatenate([np.arange(1, m + 1) / (m + 1) for m in k])
        new_t = t[positions - 1] + within * dt[positions - 1]
        repairs.append(f"filled {int(k.sum())} missing samples in {short_gap.size} short gaps "
                       f"(longest {dt[short_gap].max():.3f} s, first at t=+{t[short_gap[0]] - t0:.2f} s)")
        long_gap = np.insert(long_gap, positions, False)
        drop = np.insert(drop, positions, drop[positions - 1] | drop[positions])
        signals = {name: np.insert(x, positions, np.nan, axis=0) for name, x in signals.items()}
        t = np.insert(t, positions, new_t)
        file_row = np.insert(file_row, positions, -1)
    n = len(t)

    # NaN/inf runs: short interior ones are interpolated, the rest fail or are cut out.
    nonfinite = {name: ~np.isfinite(x).all(axis=1) & ~drop for name, x in signals.items() if name not in keep_nan}
    bad = np.zeros(n, dtype=bool)
    for flags in nonfinite.values():
        bad |= flags
    starts, stops = _runs(bad, long_gap)
    lengths = stops - starts
    interior = (starts > 0) & (stops < n)
    interior[interior] &= ~drop[starts[interior] - 1] & ~drop[stops[interior]]
    interior[interior] &= ~long_gap[starts[interior] - 1] & ~long_gap[stops[interior] - 1]
    too_long = lengths > max_missing
    if too_long.any() and cfg.long_gap == "error":
        i = int(np.flatnonzero(too_long)[0])
        s, e = starts[i], stops[i]
        names = [name for name, flags in nonfinite.items() if flags[s:e].any()]
        rows = file_row[s:e][file_row[s:e] >= 0]
        where = f"file rows {rows[0]}..{rows[-1]}, " if rows.size else ""
        raise DataError(path, f"run of {e - s} samples ({(e - s) * period:.2f} s) with NaN/inf or missing "
                              f"values in {', '.join(names)} ({where}t=+{t[s] - t0:.2f} s); runs up to "
                              f"{cfg.max_gap_repair_s:g} s are repaired (long_gap='split' cuts them out instead)")
    repair = ~too_long & interior
    removed = np.zeros(n, dtype=bool)
    for s, e in zip(starts[~repair], stops[~repair]):
        removed[s:e] = True
        why = "too long to repair" if e - s > max_missing else "at a boundary"
        repairs.append(f"cut out {e - s} samples with NaN/inf values at t=+{t[s] - t0:.2f} s ({why})")
    if repair.any():
        fill = np.zeros(n, dtype=bool)
        for s, e in zip(starts[repair], stops[repair]):
            fill[s:e] = True
        good = ~bad & ~drop
        for name, x in signals.items():
            if name in keep_nan:
                continue
            source = _sign_continuous(x[good]) if name in quaternions else x[good]
            filled = np.stack([np.interp(t[fill], t[good], source[:, j]) for j in range(x.shape[1])], axis=1)
            x[fill] = normalize(filled) if name in quaternions else filled
        in_file = fill & (file_row >= 0)  # samples filled for gaps are reported above
        counts = {name: int((flags & in_file).sum()) for name, flags in nonfinite.items() if (flags & in_file).any()}
        if counts:
            repairs.append(f"interpolated {int(in_file.sum())} rows with NaN/inf values ("
                           + ", ".join(f"{name}: {c}" for name, c in counts.items()) + ")")

    # Pieces: maximal runs of kept rows between breaks; the short ones are dropped.
    keep = ~drop & ~removed
    p_starts, p_stops = _runs(keep, long_gap)
    long_enough = p_stops - p_starts >= max(2, round(cfg.min_length_s / period))
    for s, e in zip(p_starts[~long_enough], p_stops[~long_enough]):
        repairs.append(f"dropped a {(e - s) * period:.2f} s piece at t=+{t[s] - t0:.2f} s "
                       f"(shorter than min_length_s={cfg.min_length_s:g})")
    if not long_enough.any():
        notes = [f"{n} rows spanning {t[-1] - t0:.2f} s", *(["trimmed on request"] if drop.any() else []), *repairs]
        raise DataError(path, f"no usable stretch of at least {cfg.min_length_s:g} s ({'; '.join(notes)})")
    pieces = list(zip(p_starts[long_enough], p_stops[long_enough]))
    if len(pieces) > 1:
        repairs.append(f"split into {len(pieces)} pieces")
    return [Segment(t=t[s:e], signals={name: x[s:e] for name, x in signals.items()}, repairs=list(repairs))
            for s, e in pieces]
