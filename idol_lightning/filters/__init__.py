"""Recursive filters: IDOL's orientation EKF, and the same EKF with a gyro-bias state."""
from idol_lightning.filters.gyro_bias_ekf import GyroBiasEKF
from idol_lightning.filters.orientation_ekf import OrientationEKF

__all__ = ["GyroBiasEKF", "OrientationEKF"]
