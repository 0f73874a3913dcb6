"""Sensor calibration: magnetometer hard/soft iron by ellipsoid fit, per building or per recording; OrientNet's
covariance re-predicted from the inputs (:mod:`~idol_lightning.calibration.orientnet_sigma`, imported from there)."""
from idol_lightning.calibration.magnetometer import (
    MagCalibration,
    calibration_samples,
    fit_ellipsoid,
    fit_trajectories,
)
from idol_lightning.calibration.per_recording import RecordingCalibrator

__all__ = ["MagCalibration", "RecordingCalibrator", "calibration_samples", "fit_ellipsoid", "fit_trajectories"]
