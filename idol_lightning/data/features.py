"""Network inputs and targets built from canonical trajectories (device frame)."""
from __future__ import annotations

import numpy as np

from idol_lightning.data.idol_layout import STANDARD_GRAVITY
from idol_lightning.data.trajectory import Trajectory


def orientation_inputs(traj: Trajectory, mag_calibrated: np.ndarray) -> np.ndarray:
    """OrientNet input ``(N, 9)`` float32: ``[a / g, ω (rad/s), B̃ (unit sphere)]``."""
    return np.concatenate([traj.acc / STANDARD_GRAVITY, traj.gyr, mag_calibrated], axis=1).astype(np.float32)


def valid_orientation_mask(traj: Trajectory) -> np.ndarray:
    """Steps with finite ground-truth orientation (and inside ``traj.mask`` when given)."""
    if traj.q_gt is None:
        raise ValueError(f"{traj.meta.source}: no ground-truth orientation to train on")
    valid = np.isfinite(traj.q_gt).all(axis=1)
    if traj.mask is not None:
        valid &= traj.mask
    return valid
