"""Writes small files and roots in the exact IDOL column layout, for reader tests.

The phone lies flat (z up) and turns slowly about the vertical at ``YAW_RATE``; the rig orientation
stored in ``orient*`` is the phone's composed with the inverse extrinsic, so that reading with the
same extrinsic gives the phone's orientation back. The accelerometer is in g with CoreMotion's sign
(flat and still: ``iphoneAccZ = -1``).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from idol_lightning.data import idol_layout as L
from idol_lightning.geometry import from_rotmat, from_yaw, quat_conj, quat_mul

T0 = 1_600_000_000.0  # s, Unix epoch of the first sample
YAW_RATE = 0.2  # rad/s about world z
API_YAW_OFFSET = 0.7  # rad, CoreMotion's reference frame vs ground truth

# (building, split) → {stem: subject}; train/known share subjects, unknown ones are disjoint.
DEFAULT_LAYOUT = {
    (1, "train"): {"0": 1, "1": 2},
    (1, "known"): {"2": 1},
    (1, "unknown"): {"3": 7},
    (2, "known"): {"4": 3},
    (2, "unknown"): {"5": 8},
}


def phone_orientation(t: np.ndarray) -> np.ndarray:
    """Ground-truth phone → world quaternions (N, 4) at times ``t`` (s from the start)."""
    return from_yaw(YAW_RATE * t)


def idol_frame(n: int = 500, rate_hz: float = 100.0, seed: int = 0, extrinsic: np.ndarray = L.R_STENCIL_PHONE,
               t0: float = T0) -> pd.DataFrame:
    """One recording of ``n`` samples in IDOL's columns (with ``index`` and ``stencil*``)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    q_phone = phone_orientation(t)
    rig = quat_mul(q_phone, quat_conj(from_rotmat(np.asarray(extrinsic, dtype=np.float64))))
    api = quat_mul(from_yaw(np.full(n, API_YAW_OFFSET)), q_phone)
    acc_g = np.array([0.0, 0.0, -1.0]) + 0.002 * rng.standard_normal((n, 3))
    gyr = np.array([0.0, 0.0, YAW_RATE]) + 0.001 * rng.standard_normal((n, 3))
    mag = np.array([120.0, -80.0, 300.0]) + 0.5 * rng.standard_normal((n, 3))  # hard-iron dominated
    pos = np.column_stack([0.5 * t, 0.1 * np.sin(t), np.zeros(n)])
    columns = {"index": np.arange(n), L.TIMESTAMP: t0 + t}
    for names, values in ((L.GT_ORIENT, rig), (L.GT_POS, pos), (L.API_ORIENT, api), (L.PHONE_ACC, acc_g),
                          (L.PHONE_GYR, gyr), (L.PHONE_MAG, mag), (L.RIG_ACC, -acc_g), (L.RIG_GYR, gyr)):
        columns.update(dict(zip(names, values.T)))
    return pd.DataFrame(columns)


def write_frame(path: Path, frame: pd.DataFrame) -> Path:
    """Write ``frame`` as a feather file (as the IDOL release does)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    frame.reset_index(drop=True).to_feather(path)
    return path


def write_metadata(folder: Path, entries: dict) -> Path:
    """Write ``folder/metadata.json`` with ``entries`` as given (any shape, for bad-input tests)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / L.METADATA_FILE
    path.write_text(json.dumps(entries))
    return path


def write_idol_root(root: Path, layout: dict = DEFAULT_LAYOUT, n: int = 300, calibration: dict | None = None) -> Path:
    """Write a small IDOL root: one feather file per stem and a metadata.json per folder.

    ``calibration``: stem → metadata ``calibration`` value (default ``False``).
    """
    calibration = calibration or {}
    for seed, ((building, split), stems) in enumerate(layout.items()):
        folder = root / f"building{building}" / split
        for k, stem in enumerate(stems):
            write_frame(folder / f"{stem}.feather", idol_frame(n=n, seed=10 * seed + k))
        write_metadata(folder, {stem: {L.SUBJECT_KEY: subject, L.CALIBRATION_KEY: calibration.get(stem, False)}
                                for stem, subject in stems.items()})
    return root
