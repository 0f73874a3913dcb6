"""Reader for the IDOL dataset layout (docs/data.md) into canonical trajectories (docs/data.md).

Conversions, done here once: ``t`` s from ``timestamp``; ``acc`` specific force (m/s²) =
``acc_sign · 9.80665 · iphoneAcc`` (g, CoreMotion sign); ``gyr`` rad/s and ``mag`` raw µT in the
phone frame as stored (``mag_frame="world"``: rotated into the phone frame by ``iphoneOrient``);
``q_gt = orient ⊗ q(R_stencil_phone)`` (rig → world composed with phone → rig, so phone → world);
``p_gt = processedPos`` (m); ``q_api = iphoneOrient``. Columns are read by name; ``index`` and
``stencil*`` are used only to measure the world's tilt, other columns (e.g. ``level_0``) are ignored
with a note.

The ground-truth world is not exactly level. Its tilt is measured per file (the mean of
``stencilAcc`` rotated by ``orient``, which share the ground truth's frame; without stencil columns,
the converted ``iphoneAcc`` rotated by ``q_gt``) and recorded in the trajectory's meta;
``level_world=True`` rotates ``orient`` and ``processedPos`` into the levelled world (the published
frame, ``False``, is the paper's).

``metadata.json`` per subset folder: ``{"<stem>": {"subjectID": int, "calibration": "start" | "end" |
"none" | false | true | null | [t0, t1]}}``. The strings are the published form: the calibration
rotations fill the first / last ``calibration_span_s`` seconds (an assumption, docs/data.md);
``"none"`` and ``null`` (not known) read as no calibration segment. A ``[t0, t1]`` span is in the
file's timestamp clock (Unix epoch s), or in seconds from the first sample when it only fits the
recording that way. Other keys of an entry are kept and ignored, except ``"source"`` (a string):
the recording the file is a piece of, so that pieces of one recording stay on one side of a split.
The format is described in ``docs/data.md``.
"""
from __future__ import annotations

import dataclasses
import json
import logging
import re
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from idol_lightning.data import frame_checks
from idol_lightning.data import idol_layout as L
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.data.validation import (
    DataError,
    ValidationConfig,
    check_columns,
    check_numeric,
    check_timestamps,
    drop_repeated_timestamps,
    read_feather_table,
    validate_and_repair,
)
from idol_lightning.geometry import from_rotmat, normalize, quat_conj, quat_mul, quat_rotate

log = logging.getLogger(__name__)

NO_DATA_HINT = ("create one with `idol-data simulate --preset mini --out DIR` or download the IDOL dataset "
                "(Zenodo record 4484093) and unpack it there")
_BUILDING_DIR = re.compile(r"building(\d+)")
# Canonical signal name → the file's columns.
_SIGNALS = {"orient": L.GT_ORIENT, "processedPos": L.GT_POS, "iphoneOrient": L.API_ORIENT,
            "iphoneAcc": L.PHONE_ACC, "iphoneGyro": L.PHONE_GYR, "iphoneMag": L.PHONE_MAG}
_QUATERNIONS = ("orient", "iphoneOrient")
_KNOWN_COLUMNS = frozenset(L.ALL_COLUMNS + L.OPTIONAL_COLUMNS)
CALIBRATION_SIDES = ("start", "end")
#: The IDOL reader's validation policy (data=idol): long gaps split a file, exactly repeated
#: timestamps are dropped; anything not given keeps :class:`ValidationConfig`'s default.
IDOL_VALIDATION = {"long_gap": "split", "repeated_timestamps": "drop"}
MAG_FRAMES = ("body", "world")
# Notes that read_idol_root sums up in one log line each (a pattern matching the note's start).
_SUMMED_NOTES = {r"split at a ([0-9.]+) s gap": "split at long gaps",
                 r"dropped (\d+) rows whose timestamp": "dropped repeated timestamps",
                 r"ignored columns not in the IDOL layout: (.*)": "ignored columns outside the IDOL layout"}


@dataclass
class IdolReaderConfig:
    """How IDOL-layout files are converted (defaults: the real IDOL dataset)."""

    # Phone → rig rotation: "idol" (the authors' R_stencil_phone), "identity" (data already in the
    # phone frame), or a 3×3 rotation matrix as nested lists. Typed Any so Hydra accepts all three.
    extrinsic: Any = "idol"
    acc_unit_g: bool = True  # accelerometer stored in g (else m/s²)
    acc_sign: float = L.ACC_SIGN_COREMOTION  # specific force = acc_sign · acc (CoreMotion: -1)
    trim_jostle_s: float = 0.0  # s cut off both ends (the time-sync jostles)
    trim_calibration: bool = False  # drop the calibration span given in metadata
    # s: metadata "start" / "end" mark the calibration rotations in the first / last this many seconds
    calibration_span_s: float = 60.0
    level_world: bool = False  # rotate orient and processedPos into the gravity-levelled world
    mag_frame: str = "body"  # iphoneMag as stored: "body" (phone frame) or "world" (iphoneOrient's world)
    validation: ValidationConfig = field(default_factory=lambda: ValidationConfig(**IDOL_VALIDATION))

    def __post_init__(self) -> None:
        if isinstance(self.validation, Mapping):  # e.g. from a Hydra/OmegaConf dict
            self.validation = ValidationConfig(**{**IDOL_VALIDATION, **self.validation})
        if self.trim_jostle_s < 0:
            raise ValueError(f"trim_jostle_s must be non-negative, got {self.trim_jostle_s}")
        if not self.calibration_span_s > 0:
            raise ValueError(f"calibration_span_s must be positive, got {self.calibration_span_s}")
        if self.mag_frame not in MAG_FRAMES:
            raise ValueError(f"mag_frame must be one of {MAG_FRAMES}, got {self.mag_frame!r}")
        self.extrinsic_quaternion()  # fail at start-up on a bad extrinsic

    def extrinsic_quaternion(self) -> np.ndarray:
        """``q(R_stencil_phone)`` (4,), phone → rig, scalar first."""
        if isinstance(self.extrinsic, str):
            if self.extrinsic == "identity":
                return np.array([1.0, 0.0, 0.0, 0.0])
            if self.extrinsic != "idol":
                raise ValueError(f"extrinsic must be 'idol', 'identity' or a 3x3 matrix, got {self.extrinsic!r}")
            matrix = L.R_STENCIL_PHONE
        else:
            matrix = np.asarray(self.extrinsic, dtype=np.float64)
            if matrix.shape != (3, 3):
                raise ValueError(f"extrinsic matrix must be 3x3, got shape {matrix.shape}")
        return from_rotmat(orthonormalize(matrix))


def orthonormalize(matrix: np.ndarray, tolerance: float = 0.05) -> np.ndarray:
    """The rotation nearest to ``matrix`` (SVD); fail if it is not close to one."""
    u, _, vt = np.linalg.svd(matrix)
    rotation = u @ vt
    if np.linalg.det(rotation) < 0 or np.abs(rotation - matrix).max() > tolerance:
        raise ValueError(f"extrinsic is not close to a rotation matrix: {matrix.tolist()}")
    return rotation


def read_metadata(folder: Path, allowed_subjects: Collection[int] | None = None) -> dict[str, dict]:
    """Parse and check ``folder/metadata.json`` against the folder's feather files.

    Returns stem → the entry with ``"calibration"`` parsed to ``bool | (t0, t1) | "start" | "end"``
    (``null`` and ``"none"`` → False) and any other keys as they are.
    """
    folder = Path(folder)
    path = folder / L.METADATA_FILE
    if not path.is_file():
        raise DataError(path, "metadata file not found")
    try:
        raw = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DataError(path, f"not valid JSON: {err}") from err
    expected = (f'expected {{"<stem>": {{"{L.SUBJECT_KEY}": int, "{L.CALIBRATION_KEY}": "start" | "end" | '
                f'"none" | false | true | null | [t0, t1]}}}}')
    if not isinstance(raw, dict):
        raise DataError(path, f"top level is a {type(raw).__name__}; {expected}")
    metadata = {}
    for stem, entry in raw.items():
        if not isinstance(entry, dict):
            raise DataError(path, f"entry '{stem}' is a {type(entry).__name__}; {expected}")
        check_columns(path, entry, [L.SUBJECT_KEY, L.CALIBRATION_KEY], what="key", where=f"entry '{stem}': ")
        source = entry.get(L.SOURCE_KEY)
        if source is not None and not isinstance(source, str):
            raise DataError(path, f"entry '{stem}': {L.SOURCE_KEY} must be a string (the recording this file "
                                  f"is a piece of), got {source!r}")
        subject = entry[L.SUBJECT_KEY]
        if isinstance(subject, bool) or not isinstance(subject, int):
            raise DataError(path, f"entry '{stem}': {L.SUBJECT_KEY} must be an integer, got {subject!r}")
        if allowed_subjects is not None and subject not in allowed_subjects:
            raise DataError(path, f"entry '{stem}': unknown subject {subject} (allowed: {sorted(allowed_subjects)})")
        calibration = _parse_calibration(path, stem, entry[L.CALIBRATION_KEY])
        metadata[stem] = {**entry, L.SUBJECT_KEY: subject, L.CALIBRATION_KEY: calibration}
    files = {p.stem for p in folder.glob("*.feather")}
    listed_missing = sorted(set(metadata) - files)
    if listed_missing:
        raise DataError(path, f"lists files that do not exist: {', '.join(s + '.feather' for s in listed_missing)}")
    unlisted = sorted(files - set(metadata))
    if unlisted:
        raise DataError(path, f"does not list these files: {', '.join(s + '.feather' for s in unlisted)}")
    return metadata


def _parse_calibration(path: Path, stem: str, value: Any) -> bool | str | tuple[float, float]:
    if value is None:  # JSON null: not known, so no calibration segment to use
        return False
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in (*CALIBRATION_SIDES, "none"):
        side = value.strip().lower()
        return False if side == "none" else side
    if (isinstance(value, list) and len(value) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            and value[0] < value[1]):
        return (float(value[0]), float(value[1]))
    raise DataError(path, f"entry '{stem}': {L.CALIBRATION_KEY} must be \"start\", \"end\", \"none\", false, true, "
                          f"null or [t_start, t_end] with t_start < t_end, got {value!r}")


def check_subject_pools(entries: Iterable[tuple[int, str, Path, Mapping[str, dict]]]) -> None:
    """Fail if a building's ``unknown`` subjects also appear in its ``train`` or ``known`` folder.

    ``entries``: ``(building, split, folder, metadata)`` as from :func:`discover` and :func:`read_metadata`.
    """
    by_building: dict[int, dict[str, tuple[Path, set[int]]]] = {}
    for building, split, folder, metadata in entries:
        by_building.setdefault(building, {})[split] = (folder, {e[L.SUBJECT_KEY] for e in metadata.values()})
    for splits in by_building.values():
        if "unknown" not in splits:
            continue
        unknown_folder, unknown = splits["unknown"]
        for split in ("train", "known"):
            if split in splits and unknown & splits[split][1]:
                raise DataError(unknown_folder, f"subjects {sorted(unknown & splits[split][1])} also appear in "
                                                f"{splits[split][0]}; unknown subjects must be disjoint from "
                                                f"train/known subjects")


def discover(root: Path) -> list[tuple[int, str, Path]]:
    """``(building, split, folder)`` for every ``building{b}/{split}/`` folder under ``root``, sorted."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(root, f"data root not found; {NO_DATA_HINT}")
    found = []
    for folder in root.glob("building*/*"):
        match = _BUILDING_DIR.fullmatch(folder.parent.name)
        if folder.is_dir() and match and int(match[1]) in L.BUILDINGS and folder.name in L.SPLITS:
            found.append((int(match[1]), folder.name, folder))
    if not found:
        present = sorted(p.name for p in root.iterdir())
        raise DataError(root, f"no building{{1,2,3}}/{{train,known,unknown}}/ folders (found: "
                              f"{', '.join(present) or 'nothing'}); {NO_DATA_HINT}")
    return sorted(found, key=lambda f: (f[0], L.SPLITS.index(f[1])))


def trajectory_meta(building: int | None, split: str | None, path: Path,
                    entry: Mapping | None = None) -> TrajectoryMeta:
    """Metadata of one IDOL file; ``entry`` is its record from :func:`read_metadata`, if known."""
    path = Path(path)
    name = f"building{building}/{split}/{path.stem}" if building is not None and split else path.stem
    calibration = None if entry is None else entry[L.CALIBRATION_KEY]
    return TrajectoryMeta(
        name=name, dataset="idol", source=path, building=building, split=split,
        subject=None if entry is None else entry[L.SUBJECT_KEY],
        calibration=calibration if isinstance(calibration, tuple) else None,
        has_calibration=bool(calibration),
        recording=None if entry is None else entry.get(L.SOURCE_KEY),
        calibration_at=calibration if isinstance(calibration, str) else None,
    )


def _meta_from_path(path: Path) -> TrajectoryMeta:
    match = _BUILDING_DIR.fullmatch(path.parent.parent.name)
    if match and path.parent.name in L.SPLITS:
        return trajectory_meta(int(match[1]), path.parent.name, path)
    return trajectory_meta(None, None, path)


def _absolute_span(path: Path, span: tuple[float, float], t: np.ndarray) -> tuple[float, float]:
    """A metadata calibration span in the clock of ``t`` (see the module docstring)."""
    t_first, t_last = t[0], t[-1]
    if t_first <= span[0] and span[1] <= t_last:
        return span
    if 0.0 <= span[0] and span[1] <= t_last - t_first:
        return (t_first + span[0], t_first + span[1])
    raise DataError(path, f"calibration span {list(span)} from metadata lies outside the recording "
                          f"(t = {t_first:.3f} .. {t_last:.3f} s, {t_last - t_first:.1f} s long)")


def _side_span(side: str, t: np.ndarray, span_s: float) -> tuple[float, float]:
    """The absolute span of calibration rotations at the ``side`` ("start" / "end") of ``t``."""
    if side == "start":
        return (float(t[0]), float(min(t[0] + span_s, t[-1])))
    return (float(max(t[-1] - span_s, t[0])), float(t[-1]))


def _optional_columns(table, names: list[str]) -> Optional[np.ndarray]:
    """``(N, k)`` float64 of ``names`` when all are present and numeric, else None."""
    if not all(n in table.column_names for n in names):
        return None
    if any(np.dtype(table.schema.field(n).type.to_pandas_dtype()).kind not in "iuf" for n in names):
        return None
    return np.column_stack([np.asarray(table.column(n).to_numpy(), dtype=np.float64) for n in names])


def read_idol_file(path: Path, meta: Optional[TrajectoryMeta] = None,
                   cfg: Optional[IdolReaderConfig] = None) -> list[Trajectory]:
    """Read one IDOL feather file into canonical trajectories (one, or several if the validation
    policy split it; their names then end in ``#0``, ``#1``, …).

    ``meta`` defaults to what the path tells (``building{b}/{split}/<stem>.feather``).
    """
    path = Path(path)
    cfg = cfg or IdolReaderConfig()
    meta = meta or _meta_from_path(path)
    table = read_feather_table(path)
    check_columns(path, table.column_names, L.REQUIRED_COLUMNS)
    check_numeric(path, {c: np.dtype(table.schema.field(c).type.to_pandas_dtype()) for c in L.REQUIRED_COLUMNS})
    notes = []
    unknown = [c for c in table.column_names if c not in _KNOWN_COLUMNS]
    if unknown:
        notes.append(f"ignored columns not in the IDOL layout: {', '.join(unknown)}")

    def column(name: str) -> np.ndarray:
        return np.asarray(table.column(name).to_numpy(), dtype=np.float64)

    t = column(L.TIMESTAMP)
    keep, dropped = drop_repeated_timestamps(t, cfg.validation)
    notes += dropped
    t = t[keep]
    check_timestamps(path, t, cfg.validation)
    signals = {name: np.column_stack([column(c) for c in cols])[keep] for name, cols in _SIGNALS.items()}
    rig_acc = _optional_columns(table, L.RIG_ACC)

    q_ext = cfg.extrinsic_quaternion()
    acc_scale = cfg.acc_sign * (L.STANDARD_GRAVITY if cfg.acc_unit_g else 1.0)
    if rig_acc is not None:  # the rig IMU shares the ground truth's frame
        tilt, source = frame_checks.world_tilt(signals["orient"], rig_acc[keep]), "stencilAcc"
    else:
        orient = signals["orient"]
        q_phone = quat_mul(orient, np.broadcast_to(q_ext, orient.shape).copy())
        tilt, source = frame_checks.world_tilt(q_phone, acc_scale * signals["iphoneAcc"]), "iphoneAcc"
    meta = dataclasses.replace(meta, world_tilt_deg=None if tilt is None else tilt.deg,
                               world_tilt_source=None if tilt is None else source, mag_frame=cfg.mag_frame)
    if cfg.level_world:
        if tilt is None:
            raise DataError(path, "level_world: no finite rows to measure the world's tilt on")
        signals["orient"], signals["processedPos"] = frame_checks.level(
            tilt.levelling, signals["orient"], signals["processedPos"])
        meta = dataclasses.replace(meta, world_frame="levelled")

    drop = (t < t[0] + cfg.trim_jostle_s) | (t > t[-1] - cfg.trim_jostle_s)
    if meta.calibration_at is not None:
        meta = dataclasses.replace(meta, calibration=_side_span(meta.calibration_at, t, cfg.calibration_span_s))
    elif meta.calibration is not None:
        meta = dataclasses.replace(meta, calibration=_absolute_span(path, meta.calibration, t))
    if cfg.trim_calibration and meta.calibration is not None:
        drop |= (t >= meta.calibration[0]) & (t <= meta.calibration[1])
    elif cfg.trim_calibration and meta.has_calibration:
        notes.append("calibration rotations present but their span is not in metadata: not trimmed")

    segments = validate_and_repair(path, t, signals, cfg.validation, quaternions=_QUATERNIONS, drop=drop)
    trajectories = []
    for k, seg in enumerate(segments):
        s = seg.signals
        part_meta = meta if len(segments) == 1 else dataclasses.replace(meta, name=f"{meta.name}#{k}")
        mag = s["iphoneMag"]
        if cfg.mag_frame == "world":  # the API's world → the phone frame, by the phone's own orientation
            mag = quat_rotate(quat_conj(normalize(s["iphoneOrient"])), mag)
        trajectories.append(Trajectory(
            t=seg.t, acc=acc_scale * s["iphoneAcc"], gyr=s["iphoneGyro"], mag=mag, meta=part_meta,
            q_gt=quat_mul(s["orient"], q_ext), p_gt=s["processedPos"], q_api=s["iphoneOrient"],
            repairs=notes + seg.repairs,
        ))
    return trajectories


def summarize_repairs(trajectories: Iterable[Trajectory]) -> list[str]:
    """One line per kind of repair a real download needs (long gaps split, repeated timestamps
    dropped, unknown columns ignored): how many files, and what."""
    found: dict[str, dict[Path, set[str]]] = {}  # kind → file → the matched values
    for tr in trajectories:
        for note in tr.repairs:
            for pattern, kind in _SUMMED_NOTES.items():
                match = re.match(pattern, note)
                if match:
                    found.setdefault(kind, {}).setdefault(tr.meta.source, set()).add(match[1])
    lines = []
    for kind, files in found.items():
        values = [v for vs in files.values() for v in vs]
        if kind == "split at long gaps":
            detail = f"{len(values)} gaps, longest {max(map(float, values)):.1f} s"
        elif kind == "dropped repeated timestamps":
            detail = f"{sum(map(int, values))} rows"
        else:
            detail = ", ".join(sorted({c for v in values for c in v.split(", ")}))
        lines.append(f"{kind} in {len(files)} files ({detail})")
    return lines


def _select(root: Path, buildings: Collection[int] | None,
            splits: Collection[str] | None) -> list[tuple[int, str, Path]]:
    """The discovered folders of the requested buildings and splits."""
    for b in buildings or ():
        if b not in L.BUILDINGS:
            raise ValueError(f"unknown building {b!r}; buildings are {L.BUILDINGS}")
    for s in splits or ():
        if s not in L.SPLITS:
            raise ValueError(f"unknown split {s!r}; splits are {L.SPLITS}")
    folders = discover(root)
    chosen = [f for f in folders if (buildings is None or f[0] in buildings) and (splits is None or f[1] in splits)]
    if not chosen:
        available = ", ".join(f"building{b}/{s}" for b, s, _ in folders)
        raise DataError(root, f"no folder for buildings={list(buildings or [])} splits={list(splits or [])} "
                              f"(available: {available})")
    return chosen


def read_idol_root(root: Path, buildings: Collection[int] | None = None, splits: Collection[str] | None = None,
                   cfg: Optional[IdolReaderConfig] = None,
                   allowed_subjects: Collection[int] | None = None) -> list[Trajectory]:
    """Read every trajectory of the chosen buildings/splits under ``root``, sorted by name.

    Stops at the first bad file or folder (:class:`DataError`); ``idol-data validate`` lists them all.
    """
    folders = _select(Path(root), buildings, splits)
    entries = [(b, s, folder, read_metadata(folder, allowed_subjects)) for b, s, folder in folders]
    check_subject_pools(entries)
    trajectories = []
    for building, split, folder, metadata in entries:
        for stem, entry in metadata.items():
            path = folder / f"{stem}.feather"
            trajectories += read_idol_file(path, trajectory_meta(building, split, path, entry), cfg)
    for line in summarize_repairs(trajectories):
        log.info("%s: %s", root, line)
    return sorted(trajectories, key=lambda tr: tr.meta.name)
