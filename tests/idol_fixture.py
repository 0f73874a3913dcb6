"""Writes small files and roots in the IDOL column layout, built to the published description
(Zenodo record 4484093; docs/data.md), for reader and download-check tests.

By default the phone lies flat (z up) and turns slowly about the vertical at ``YAW_RATE``; ``rate``
gives any body rate instead (``TUMBLE``: turning about all three axes), integrated from the identity.
The rig orientation stored in ``orient*`` is the phone's composed with the inverse extrinsic, so
that reading with the same extrinsic gives the phone's orientation back. The accelerometer is in g
with CoreMotion's sign (flat and still: ``iphoneAccZ = -1``); ``stencilAcc*`` is the rig IMU's
specific force in the rig frame (m/s², +g up: an assumption about the Xsens unit and sign, which the
tilt estimate does not depend on). ``iphoneMag*`` is a static field in the phone frame plus a hard
iron (``mag_frame="world"``: the field expressed in ``iphoneOrient``'s world instead, constant while
turning). ``tilt`` (a quaternion, true level world → the published world) tilts the ground truth's
world against gravity, as the published one is.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from idol_lightning.data import idol_layout as L
from idol_lightning.geometry import from_rotmat, from_yaw, integrate_gyro, quat_conj, quat_mul, quat_rotate

T0 = 1_600_000_000.0  # s, Unix epoch of the first sample
YAW_RATE = 0.2  # rad/s about world z
API_YAW_OFFSET = 0.7  # rad, CoreMotion's reference frame vs ground truth
EARTH_FIELD = np.array([20.0, 0.0, -45.0])  # µT in the level world (a mid-latitude field, dip ≈ 66°)
HARD_IRON = np.array([120.0, -80.0, 300.0])  # µT, phone frame (hard-iron dominated, as phones are)


def TUMBLE(t: np.ndarray) -> np.ndarray:
    """A body rate (N, 3) rad/s turning about all three axes (up to about 1.5 rad/s)."""
    return np.column_stack([1.2 * np.sin(0.9 * t), 0.9 * np.cos(0.6 * t + 0.3), 0.2 + 0.8 * np.sin(0.35 * t)])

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
               t0: float = T0, rate=None, tilt: np.ndarray | None = None, mag_frame: str = "body",
               api_yaw: float = API_YAW_OFFSET) -> pd.DataFrame:
    """One recording of ``n`` samples in IDOL's columns (with ``index`` and ``stencil*``); see the
    module docstring for ``rate``, ``tilt`` and ``mag_frame``; ``api_yaw`` (rad) is the heading of
    ``iphoneOrient``'s world against the ground truth's."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    if rate is None:
        omega = np.tile([0.0, 0.0, YAW_RATE], (n, 1))
        q_level = phone_orientation(t)
    else:
        omega = np.asarray(rate(t), dtype=np.float64)
        q_level = integrate_gyro(np.array([1.0, 0.0, 0.0, 0.0]), omega[:-1], np.diff(t))
    q_tilt = np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]) if tilt is None else np.asarray(tilt), (n, 4)).copy()
    q_phone = quat_mul(q_tilt, q_level)  # phone → the published (tilted) world
    R_ext = np.asarray(extrinsic, dtype=np.float64)
    rig = quat_mul(q_phone, quat_conj(np.broadcast_to(from_rotmat(R_ext), (n, 4)).copy()))
    api = quat_mul(from_yaw(np.full(n, api_yaw)), q_level)
    up_phone = quat_rotate(quat_conj(q_level), np.tile([0.0, 0.0, 1.0], (n, 1)))  # level world's up, phone frame
    acc_g = -up_phone + 0.002 * rng.standard_normal((n, 3))
    gyr = omega + 0.001 * rng.standard_normal((n, 3))
    if mag_frame == "body":
        mag = quat_rotate(quat_conj(q_level), np.tile(EARTH_FIELD, (n, 1))) + HARD_IRON
    else:  # the field in iphoneOrient's world: constant however the phone turns
        mag = np.tile(quat_rotate(from_yaw(np.array(api_yaw)), EARTH_FIELD), (n, 1))
    mag = mag + 0.5 * rng.standard_normal((n, 3))
    pos = quat_rotate(q_tilt, np.column_stack([0.5 * t, 0.1 * np.sin(t), np.zeros(n)]))
    stencil_acc = (R_ext @ (L.STANDARD_GRAVITY * up_phone).T).T
    columns = {"index": np.arange(n), L.TIMESTAMP: t0 + t}
    for names, values in ((L.GT_ORIENT, rig), (L.GT_POS, pos), (L.API_ORIENT, api), (L.PHONE_ACC, acc_g),
                          (L.PHONE_GYR, gyr), (L.PHONE_MAG, mag), (L.RIG_ACC, stencil_acc),
                          (L.RIG_GYR, (R_ext @ gyr.T).T)):
        columns.update(dict(zip(names, values.T)))
    return pd.DataFrame(columns)


def tilt_quaternion(deg: float, azimuth_deg: float = 30.0) -> np.ndarray:
    """A tilt by ``deg`` about the horizontal axis at ``azimuth_deg`` from x (4,)."""
    a = np.radians(azimuth_deg)
    half = 0.5 * np.radians(deg)
    return np.array([np.cos(half), np.sin(half) * np.cos(a), np.sin(half) * np.sin(a), 0.0])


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


def write_idol_root(root: Path, layout: dict = DEFAULT_LAYOUT, n: int = 300, calibration: dict | None = None,
                    **frame) -> Path:
    """Write a small IDOL root: one feather file per stem and a metadata.json per folder.

    ``calibration``: stem → metadata ``calibration`` value (default ``False``); ``frame``: keyword
    arguments of :func:`idol_frame` for every file.
    """
    calibration = calibration or {}
    for seed, ((building, split), stems) in enumerate(layout.items()):
        folder = root / f"building{building}" / split
        for k, stem in enumerate(stems):
            write_frame(folder / f"{stem}.feather", idol_frame(n=n, seed=10 * seed + k, **frame))
        write_metadata(folder, {stem: {L.SUBJECT_KEY: subject, L.CALIBRATION_KEY: calibration.get(stem, False)}
                                for stem, subject in stems.items()})
    return root


def write_published_root(root: Path, mag_frame: str = "body", n: int = 3000) -> Path:
    """A root with every case of the published description (docs/data.md): calibration given as
    ``"start"`` / ``"end"`` / ``"none"``, shuffled columns with an extra ``level_0``, a 15 s gap,
    exactly repeated timestamps, a world tilted by 0.5–4°, ``iphoneOrient`` 105° off in heading in
    building 2 and the phone tumbling (30 s files). ``mag_frame="world"``: the magnetometer variant
    expressed in ``iphoneOrient``'s world."""
    root = Path(root)
    layout = {(1, "train"): {"0": 1, "1": 2, "2": 1}, (1, "known"): {"3": 1}, (1, "unknown"): {"4": 7},
              (2, "known"): {"5": 3, "6": 4}, (2, "unknown"): {"7": 8}}
    calibration = {"0": "start", "1": "end", "2": "none", "5": "start"}
    rng = np.random.default_rng(0)
    for seed, ((building, split), stems) in enumerate(layout.items()):
        folder = root / f"building{building}" / split
        for k, stem in enumerate(stems):
            frame = idol_frame(n=n, seed=10 * seed + k, rate=TUMBLE, mag_frame=mag_frame,
                               tilt=tilt_quaternion(rng.uniform(0.5, 4.0), rng.uniform(0, 360)),
                               api_yaw=np.radians(-105.0) if building == 2 else API_YAW_OFFSET)
            if stem == "1":  # columns in another order, and the index column pandas leaves behind
                columns = list(frame.columns)
                rng.shuffle(columns)
                frame = frame[columns].assign(level_0=np.arange(n))
            if stem == "3":
                frame.loc[n // 2:, L.TIMESTAMP] += 15.0
            if stem == "5":
                frame = pd.concat([frame, frame.iloc[[100, 2000]]]).sort_index(kind="stable")
            write_frame(folder / f"{stem}.feather", frame)
        write_metadata(folder, {stem: {L.SUBJECT_KEY: subject, L.CALIBRATION_KEY: calibration.get(stem, False)}
                                for stem, subject in stems.items()})
    return root
