"""Bringing an orientation estimate into the ground truth's frame before it is scored: the one place
every orientation score (the scorer, the EKF tuning, the diagnostics) aligns.
"""
from __future__ import annotations

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.metrics.orientation import align_heading, align_orientation, orientation_errors

# "none": predictions are in the ground truth's frame; "start": orientations aligned by the first
# scored step's orientation and positions translated to its position; "start_yaw": as "start",
# and positions also rotated about z by the initial heading difference (needs orientations);
# "heading": orientations rotated about z by one heading offset, the circular mean over the
# trajectory's scored steps (metrics.heading_offset: a z-up frame differs from the ground truth's
# by a heading only), positions translated to the start and rotated by the same offset.
ALIGN_MODES = ("none", "start", "start_yaw", "heading")


def _first(valid: np.ndarray) -> int:
    return int(np.argmax(valid))


def align_to_truth(q_est: np.ndarray, q_gt: np.ndarray, valid: np.ndarray, align: str) -> np.ndarray:
    """``q_est (N, 4)`` brought into the ground truth's frame by ``align`` (one of ``ALIGN_MODES``),
    using the ``valid (N,)`` steps: the one place every orientation score aligns."""
    if align == "none" or not valid.any():
        return q_est
    if align == "heading":
        return align_heading(q_est, q_gt, valid)
    return align_orientation(q_est, q_gt, at=_first(valid))


def aligned_errors(traj: Trajectory, q: np.ndarray, align: str = "none") -> np.ndarray:
    """Per-step angle error (rad) of ``q (N, 4)`` as the scorer computes it; NaN where not scored
    (no finite ground truth, or outside ``traj.mask``)."""
    valid = np.isfinite(traj.q_gt).all(axis=1)
    if traj.mask is not None:
        valid &= np.asarray(traj.mask, dtype=bool)
    errors = np.full(len(traj), np.nan)
    if valid.any():
        q = align_to_truth(q, traj.q_gt, valid, align)
        errors[valid] = orientation_errors(traj.q_gt[valid], q[valid]).numpy()
    return errors
