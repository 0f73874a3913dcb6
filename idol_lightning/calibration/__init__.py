"""Sensor calibration: magnetometer hard/soft iron by ellipsoid fit."""
from idol_lightning.calibration.magnetometer import (
    MagCalibration,
    calibration_samples,
    fit_ellipsoid,
    fit_trajectories,
)

__all__ = ["MagCalibration", "calibration_samples", "fit_ellipsoid", "fit_trajectories"]
