"""The magnetometer calibration an OrientNet checkpoint was trained with, read from the checkpoint.

A checkpoint written by ``train.py`` keeps its data module's state under :data:`DATAMODULE_STATE_KEY`:
either one ellipsoid calibration per building (keyed ``<dataset>/building<k>``), or, for a model
trained with ``data.calibration=recording``, the options with which each new file is calibrated
from its own readings (:class:`~idol_lightning.calibration.per_recording.RecordingCalibrator`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional

import torch

from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.calibration.per_recording import RecordingCalibrator
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError

DATAMODULE_STATE_KEY = "OrientationDataModule"


def checkpoint_calibrations(checkpoint: Mapping[str, Any] | str | Path, key: str = DATAMODULE_STATE_KEY
                            ) -> tuple[dict[str, MagCalibration], Optional[RecordingCalibrator]]:
    """``(calibrations per building, recording calibrator or None)`` of a checkpoint (a path or its
    loaded dict), from its data module's state under ``key`` (a joint checkpoint's is
    ``"JointDataModule"``); raises ``DataError`` (a ``ValueError``) naming the file when it holds neither."""
    where = "checkpoint" if isinstance(checkpoint, Mapping) else str(checkpoint)
    if not isinstance(checkpoint, Mapping):
        checkpoint = torch.load(checkpoint, map_location="cpu", weights_only=False)
    state = checkpoint.get(key, {})
    if "recording" in state:  # trained with data.calibration=recording
        return {}, RecordingCalibrator.from_dict(state["recording"])
    calibrations = state.get("calibrations", {})
    if not calibrations:
        raise DataError(where, "checkpoint has no magnetometer calibration (was it written by train.py?)")
    return {k: MagCalibration.from_dict(v) for k, v in calibrations.items()}, None


def calibration_for(traj: Trajectory, calibrations: Mapping[str, MagCalibration],
                    recording: Optional[RecordingCalibrator] = None) -> MagCalibration:
    """``traj``'s calibration: its own (``recording`` given; a stream's first chunk must hold the
    seconds that determine it), else its building's, else a model's only one (e.g. a model trained
    in one building applied in another)."""
    if recording is not None:
        return recording(traj)
    key = f"{traj.meta.dataset}/building{traj.meta.building}"
    if key in calibrations:
        return calibrations[key]
    if len(calibrations) == 1:
        return next(iter(calibrations.values()))
    raise KeyError(f"{traj.meta.source}: no calibration for {key}; have {sorted(calibrations)}")
