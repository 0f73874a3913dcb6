"""The phone API's error statistics, scored as the Tyrex Nexus 5 reference numbers are (docs/results.md).

The real-phone reference (``/work/shared/data/tyrex_nexus5/README.md``, "Reference orientation
numbers") scores each file of about a minute with one constant yaw offset fitted on its samples
500–1000 (5–10 s) and reports the angle RMSE (rad) over the whole file, as a mean over files, split
into trials recorded with (``Dist``) and without (``NoDist``) magnetic perturbations. The same is
done here for

* a simulated root: each recording is cut into pieces of ``piece_s`` seconds (the Tyrex files are
  10–120 s). By the RMS field distortion ``|B(p) − B_earth|`` along its walked path a piece plays
  the role of ``NoDist`` below ``NODIST_BELOW_UT`` (5 µT, the geometric mean of the Tyrex
  magnetometer residuals: NoDist 1.8, Dist 14 µT RMS median; ``summary.csv`` ``d_mag_resid_rms_uT``),
  of ``Dist`` from ``DIST_FROM_UT`` (14 µT, the Tyrex Dist median), and is ``between`` otherwise;
* a Tyrex-layout root (``iphoneOrient*`` = Android's rotation vector): each file is a piece and its
  trial's folder name says Dist or NoDist.

Every piece also gets the RMSE with one yaw offset fitted on all its samples (Table 1's way) and its
tilt RMSE (deg, the angle between the estimated and true gravity directions in the device frame).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from idol_lightning.data.idol_layout import API_ORIENT, GT_ORIENT, GT_POS
from idol_lightning.data.simulator.buildings import make_building
from idol_lightning.data.simulator.dataset import SIMULATION_FILE, stencil_phone_quaternion
from idol_lightning.data.simulator.figures import to_building_frame
from idol_lightning.data.simulator.motion import RATE
from idol_lightning.geometry.quaternion import boxminus, from_yaw, quat_conj, quat_mul, quat_rotate
from idol_lightning.metrics import heading_offset

NODIST_BELOW_UT = 5.0  # µT, RMS field distortion under which a simulated piece counts as NoDist
DIST_FROM_UT = 14.0  # µT, RMS field distortion from which it counts as Dist
CLASSES = ("all", "NoDist", "between", "Dist")
FIT_SAMPLES = (500, 1000)  # samples (at 100 Hz) the Tyrex scoring fits the yaw offset on


@dataclass(frozen=True)
class PieceError:
    """One scored piece: its source, class (``NoDist``/``between``/``Dist``), length (s), field distortion (µT RMS,
    NaN for real data) and errors: RMSE (rad) with the yaw fitted on 5–10 s and on all samples, tilt (deg)."""

    source: str
    disturbance: str
    seconds: float
    distortion_uT: float
    rmse_yaw5s: float
    rmse_yawall: float
    tilt_rmse_deg: float


def piece_errors(q_gt: np.ndarray, q_api: np.ndarray) -> tuple[float, float, float]:
    """``(rmse_yaw5s, rmse_yawall, tilt_rmse_deg)`` of an API estimate ``(N, 4)`` against ``q_gt (N, 4)``
    (device → world each, the API in its own z-up frame)."""
    lo, hi = FIT_SAMPLES if len(q_gt) > FIT_SAMPLES[1] else (0, len(q_gt))

    def rmse(psi: float) -> float:
        aligned = quat_mul(np.broadcast_to(from_yaw(np.array(psi)), q_api.shape), q_api)
        return float(np.sqrt(np.mean(np.sum(boxminus(q_gt, aligned) ** 2, axis=-1))))

    up = np.array([0.0, 0.0, 1.0])
    g_gt = quat_rotate(quat_conj(q_gt), np.broadcast_to(up, (len(q_gt), 3)))
    g_api = quat_rotate(quat_conj(q_api), np.broadcast_to(up, (len(q_api), 3)))
    tilt = np.arccos(np.clip(np.sum(g_gt * g_api, axis=-1), -1.0, 1.0))
    return (rmse(float(heading_offset(q_api[lo:hi], q_gt[lo:hi]))), rmse(float(heading_offset(q_api, q_gt))),
            float(np.degrees(np.sqrt(np.mean(tilt**2)))))


def simulated_pieces(root: Path, piece_s: float = 60.0) -> list[PieceError]:
    """Score every recording of a simulated ``root`` in pieces of ``piece_s`` s (a last piece under 10 s dropped)."""
    root = Path(root)
    path = root / SIMULATION_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path}: missing; api statistics need a dataset written by simulate_dataset")
    description = json.loads(path.read_text())
    seed, field = int(description["seed"]), description.get("field_model", "dipoles")
    buildings, pieces = {}, []
    size, q_sp = int(round(piece_s * RATE)), stencil_phone_quaternion()
    for name, record in description["recordings"].items():
        b = int(name.split("/")[0].removeprefix("building"))
        building = buildings.setdefault(b, make_building(b, seed, field))
        frame = pd.read_feather(root / f"{name}.feather")
        q_gt = quat_mul(frame[GT_ORIENT].to_numpy(copy=True), q_sp)
        q_api = frame[API_ORIENT].to_numpy(copy=True)
        p = to_building_frame(building, frame[GT_POS].to_numpy(copy=True), np.array(record["origin_xy"]))
        distortion = np.linalg.norm(building.field(p) - building.earth_field, axis=-1)
        for start in range(0, len(frame), size):
            stop = min(start + size, len(frame))
            if stop - start < 10 * RATE:
                continue
            rms = float(np.sqrt(np.mean(distortion[start:stop] ** 2)))
            kind = "NoDist" if rms < NODIST_BELOW_UT else ("Dist" if rms >= DIST_FROM_UT else "between")
            pieces.append(PieceError(f"{name}@{start / RATE:.0f}s", kind,
                                     (stop - start) / RATE, rms, *piece_errors(q_gt[start:stop], q_api[start:stop])))
    return pieces


def tyrex_pieces(root: Path) -> list[PieceError]:
    """Score every file of a Tyrex-layout root (``building1/<split>/<N>.feather`` + ``metadata.json`` whose
    ``source`` names the trial, ``…_Dist_…`` or ``…_NoDist_…``); ``orient*`` is the phone's ground truth."""
    pieces = []
    for meta_path in sorted(Path(root).glob("building*/*/metadata.json")):
        for stem, info in json.loads(meta_path.read_text()).items():
            frame = pd.read_feather(meta_path.parent / f"{stem}.feather")
            kind = "NoDist" if "_NoDist_" in info["source"] else "Dist"
            pieces.append(PieceError(info["source"], kind, len(frame) / RATE, float("nan"),
                                     *piece_errors(frame[GT_ORIENT].to_numpy(copy=True),
                                                   frame[API_ORIENT].to_numpy(copy=True))))
    return pieces


def summarize(pieces: list[PieceError]) -> dict:
    """Per class (:data:`CLASSES`): pieces, hours, share of time, and the mean and median over
    pieces of each error."""
    out = {}
    total = sum(p.seconds for p in pieces)
    for kind in CLASSES:
        chosen = [p for p in pieces if kind == "all" or p.disturbance == kind]
        row = {"pieces": len(chosen), "hours": sum(p.seconds for p in chosen) / 3600.0,
               "time_share": sum(p.seconds for p in chosen) / total if total else float("nan")}
        for key in ("rmse_yaw5s", "rmse_yawall", "tilt_rmse_deg"):
            values = np.array([getattr(p, key) for p in chosen])
            row[f"{key}_mean"] = float(values.mean()) if len(values) else float("nan")
            row[f"{key}_median"] = float(np.median(values)) if len(values) else float("nan")
        out[kind] = row
    return out


def pieces_as_dicts(pieces: list[PieceError]) -> list[dict]:
    """JSON-ready rows."""
    return [asdict(p) for p in pieces]
