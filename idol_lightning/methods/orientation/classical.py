"""Gyro integration and the classical 9-axis filters (Madgwick, Mahony, VQF, MUSE) as orientation methods.

Magnetometer for the classical filters (``calibration`` of :class:`ClassicalMethod`): the filters
assume a calibrated field, as a phone's OS would deliver it. Fairness rule: no baseline gets a
worse calibration than OrientNet's (an ellipsoid fitted on the building's training data, stored in
the checkpoint). The default ``"auto"`` takes, in order: an ellipsoid fitted on the trajectory's own
calibration segment (``meta.calibration``; it sees this recording's hard iron, so it is at least as
good as the model's); else the OrientNet checkpoint's calibration, when one is given (the model's
own input); else a fit on the whole trajectory (which needs rotations about all axes: walking
alone, mostly about the vertical, does not determine the ellipsoid, and then it fails with a clear
error). ``"checkpoint"`` always uses the checkpoint's calibration; ``"none"`` passes the readings as
they are (for data whose magnetometer is already calibrated).
"""
from __future__ import annotations

import inspect
import logging
from typing import Any, Callable, Mapping, Optional

import numpy as np
import vqf

from idol_lightning.calibration.magnetometer import MagCalibration, calibration_samples, fit_ellipsoid
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.filters.classical import madgwick, mahony, vqf_filter
from idol_lightning.filters.gyro import gyro_integration
from idol_lightning.filters.muse import MuseParams, muse
from idol_lightning.methods.base import MethodOutput
from idol_lightning.methods.orientation.base import (
    IDENTITY, ORIENTNET, OrientationMethod, from_true_start, need_ground_truth, orientnet_predictor, step_dt,
)

log = logging.getLogger(__name__)

CALIBRATION_POLICIES = ("auto", "checkpoint", "none")


class GyroMethod(OrientationMethod):
    """Raw gyro integration from the true initial orientation (dead reckoning)."""

    name = "gyro"
    align = "none"

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        return need_ground_truth(traj)

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q_rel = gyro_integration(traj.gyr, IDENTITY, step_dt(traj))
        return MethodOutput(q=from_true_start(traj, q_rel))


def _muse(acc, gyr, mag, rate_hz, **params):
    return muse(acc, gyr, mag, rate_hz, MuseParams(**params))


FILTERS: dict[str, Callable[..., np.ndarray]] = {"madgwick": madgwick, "mahony": mahony, "vqf": vqf_filter,
                                                 "muse": _muse}


def _filter_parameters(name: str) -> set[str]:
    """Parameter names each filter accepts (so typos fail at construction)."""
    if name == "vqf":
        return {"offline", *vqf.VQF(0.01).params}
    if name == "muse":
        return set(inspect.signature(MuseParams).parameters)
    return {p.name for p in inspect.signature(FILTERS[name]).parameters.values() if p.kind is p.KEYWORD_ONLY}


class ClassicalMethod(OrientationMethod):
    """A classical 9-axis filter (Madgwick, Mahony, VQF, MUSE) on the calibrated magnetometer.

    ``filter``: one of :data:`FILTERS`; ``params``: the filter's parameters (authors' defaults when
    left out; see ``conf/methods/orientation.yaml``); ``calibration``: one of
    :data:`CALIBRATION_POLICIES` (module doc); ``checkpoint``: the OrientNet checkpoint whose
    calibration ``"checkpoint"`` uses and ``"auto"`` falls back to. The filter runs at the
    trajectory's median rate on the field in µT.
    """

    align = "heading"
    uses_checkpoint = ORIENTNET

    def __init__(self, filter: str, params: Optional[Mapping[str, Any]] = None, calibration: str = "auto",
                 checkpoint: Optional[str] = None, name: Optional[str] = None, align: Optional[str] = None) -> None:
        if filter not in FILTERS:
            raise ValueError(f"ClassicalMethod: unknown filter {filter!r}; choose one of {sorted(FILTERS)}")
        if calibration not in CALIBRATION_POLICIES:
            raise ValueError(f"ClassicalMethod({filter}): calibration must be one of {CALIBRATION_POLICIES}, "
                             f"got {calibration!r}")
        if calibration == "checkpoint" and checkpoint is None:
            raise ValueError(f"ClassicalMethod({filter}): calibration='checkpoint' needs an OrientNet checkpoint")
        self.params = dict(params or {})
        unknown = sorted(set(self.params) - _filter_parameters(filter))
        if unknown:
            raise ValueError(f"ClassicalMethod({filter}): unknown parameters {unknown}; "
                             f"accepted: {sorted(_filter_parameters(filter))}")
        if filter == "muse":
            MuseParams(**self.params)  # validates the values now rather than on the first trajectory
        self.filter, self.calibration = filter, calibration
        self.checkpoint = None if checkpoint is None else str(checkpoint)
        super().__init__(name if name is not None else filter, align)

    def calibration_for(self, traj: Trajectory) -> Optional[MagCalibration]:
        """The calibration the policy picks for ``traj`` (None for ``"none"``)."""
        if self.calibration == "none":
            return None
        if self.calibration == "auto":
            own = segment_calibration(traj)
            if own is not None:
                return own
            if self.checkpoint is None:
                return whole_trajectory_calibration(traj)
        return orientnet_predictor(self.checkpoint).calibration_for(traj)

    def magnetometer(self, traj: Trajectory) -> np.ndarray:
        """The field the filter gets, ``(N, 3)`` µT."""
        cal = self.calibration_for(traj)
        return traj.mag if cal is None else cal.field_strength_uT * np.asarray(cal.apply(traj.mag))

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q = FILTERS[self.filter](traj.acc, traj.gyr, self.magnetometer(traj), traj.rate, **self.params)
        return MethodOutput(q=q)


def segment_calibration(traj: Trajectory) -> Optional[MagCalibration]:
    """Ellipsoid fit on ``traj``'s calibration segment; None without one or when it does not determine the fit."""
    if traj.meta.calibration is None:
        return None
    try:
        return fit_ellipsoid(calibration_samples([traj], "calibration"))
    except ValueError as err:
        log.warning("%s: calibration segment %s unusable (%s)", traj.meta.source, traj.meta.calibration, err)
        return None


def whole_trajectory_calibration(traj: Trajectory) -> MagCalibration:
    """Ellipsoid fit on every sample of ``traj``; raises a clear error when the motion does not determine it."""
    try:
        return fit_ellipsoid(calibration_samples([traj], "all"))
    except ValueError as err:
        raise ValueError(f"{traj.meta.source}: cannot calibrate the magnetometer on this trajectory, which has no "
                         f"usable calibration segment ({err}); give the OrientNet checkpoint (its calibration "
                         f"is used then) or calibration='none'") from err
