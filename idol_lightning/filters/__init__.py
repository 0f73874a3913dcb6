"""Recursive filters: IDOL's orientation EKF and the same EKF with a gyro-bias state (numpy, and
differentiable on torch); the classical
orientation filters the paper compares against (gyro integration, Madgwick, Mahony, VQF, MUSE;
docs/methods.md); TLIO's EKF is :mod:`idol_lightning.filters.tlio_ekf`."""
from idol_lightning.filters.classical import check_imu_inputs, madgwick, mahony, vqf_filter
from idol_lightning.filters.gyro import gyro_integration
from idol_lightning.filters.gyro_bias_ekf import DifferentiableGyroBiasEKF, GyroBiasEKF
from idol_lightning.filters.muse import MuseParams, muse, static_mask, triad
from idol_lightning.filters.orientation_ekf import OrientationEKF

__all__ = ["DifferentiableGyroBiasEKF", "GyroBiasEKF", "MuseParams", "OrientationEKF", "check_imu_inputs", "gyro_integration", "madgwick",
           "mahony", "muse", "static_mask", "triad", "vqf_filter"]
