"""Imported recordings written in the IDOL layout (``idol-data import ... --out ROOT``, docs/data.md).

``ROOT/building<b>/<split>/<stem>.feather`` with every column the IDOL reader requires, and the
folder's ``metadata.json`` updated (``subjectID``, ``calibration: false``). Conversions are the
reader's inverted, so that reading the file back gives the imported trajectory: ``iphoneAcc`` in g
with CoreMotion's sign, ``orient = q_gt ⊗ q(R_stencil_phone)⁻¹`` (the reader's default extrinsic),
``processedPos = p_gt``, ``iphoneOrient = q_api``. What the recording does not have is written as
NaN: a file without ground truth can be predicted on (``idol-predict``) but not trained on (the
reader rejects its NaN ground truth), one without a phone orientation has no ``api`` baseline.
"""
from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from idol_lightning.data import idol_layout as L
from idol_lightning.data.idol_reader import IdolReaderConfig
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError
from idol_lightning.geometry import quat_conj, quat_mul


def stem_for(name: str) -> str:
    """A file stem from a recording's name (letters, digits, ``-``, ``_`` and ``.`` kept)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "recording"


def missing_signals(traj: Trajectory) -> list[str]:
    """What the IDOL layout has that ``traj`` lacks (written as NaN)."""
    missing = []
    for name, value in (("ground-truth orientation", traj.q_gt), ("ground-truth position", traj.p_gt),
                        ("phone orientation", traj.q_api), ("magnetometer", traj.mag)):
        if value is None or not np.isfinite(value).any():
            missing.append(name)
    return missing


def write_idol_file(root: Path, traj: Trajectory, building: int, split: str, stem: str, subject: int = 0) -> Path:
    """Write ``traj`` to ``root/building<building>/<split>/<stem>.feather`` and list it in the folder's
    ``metadata.json`` (an existing entry of that stem is replaced); returns the file's path."""
    if building not in L.BUILDINGS or split not in L.SPLITS:
        raise ValueError(f"building must be one of {L.BUILDINGS} and split one of {L.SPLITS}, "
                         f"got building{building}/{split}")
    folder = Path(root) / f"building{building}" / split
    n = len(traj)
    nan = np.full((n, 4), np.nan)
    q_ext = IdolReaderConfig().extrinsic_quaternion()
    rig = nan if traj.q_gt is None else quat_mul(traj.q_gt, np.broadcast_to(quat_conj(q_ext), (n, 4)).copy())
    columns = {"index": np.arange(n), L.TIMESTAMP: np.asarray(traj.t, dtype=np.float64)}
    for names, values in ((L.GT_ORIENT, rig), (L.GT_POS, nan[:, :3] if traj.p_gt is None else traj.p_gt),
                          (L.API_ORIENT, nan if traj.q_api is None else traj.q_api),
                          (L.PHONE_ACC, np.asarray(traj.acc) / (L.ACC_SIGN_COREMOTION * L.STANDARD_GRAVITY)),
                          (L.PHONE_GYR, traj.gyr), (L.PHONE_MAG, traj.mag)):
        columns.update(zip(names, np.asarray(values, dtype=np.float64).T))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{stem}.feather"
    pd.DataFrame(columns).to_feather(path)
    meta_path = folder / L.METADATA_FILE
    entries = {}
    if meta_path.is_file():
        try:
            entries = json.loads(meta_path.read_text())
        except json.JSONDecodeError as err:
            raise DataError(meta_path, f"not valid JSON: {err}") from err
    entries[stem] = {L.SUBJECT_KEY: int(subject), L.CALIBRATION_KEY: False}
    meta_path.write_text(json.dumps(entries, indent=1) + "\n")
    return path


def import_recordings(sources: Sequence[Path], root: Path, building: int = 1, split: str = "known",
                      subject: int = 0, **read_options) -> list[tuple[Path, Trajectory, list[str]]]:
    """Read every recording of ``sources`` (:func:`~idol_lightning.data.importers.read_recording`
    with ``read_options``) and write it under ``root`` (:func:`write_idol_file`; pieces of a split
    recording get ``_<k>`` stems). Returns ``(written file, trajectory, missing signals)`` per file."""
    from idol_lightning.data.importers import read_recording

    written = []
    for source in map(Path, sources):
        pieces = read_recording(source, **read_options)
        for k, traj in enumerate(pieces):
            stem = stem_for(source.stem if source.is_file() else source.name) + (f"_{k}" if len(pieces) > 1 else "")
            path = write_idol_file(root, traj, building, split, stem, subject)
            written.append((path, traj, missing_signals(traj)))
    return written
