"""Recursive filters: IDOL's orientation EKF."""
from idol_lightning.filters.orientation_ekf import OrientationEKF

__all__ = ["OrientationEKF"]
