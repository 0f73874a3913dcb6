"""The site's Earth field (strength, inclination) estimated from recordings with ground-truth orientation.

A real dataset's site field (``data.recording_calibration.site_field_uT`` / ``site_inclination_deg``,
:mod:`~idol_lightning.calibration.per_recording`) is the user's to give; where the data hold
undisturbed recordings with ground truth, it can come from them. Per trajectory the raw readings
(µT, device frame) are fitted as ``m_i = R_iᵀ B + o`` by linear least squares, with ``R_i`` the
ground truth (device → world, z up), ``B`` the world field (µT) and ``o`` the hard iron (µT); the
strength is ``|B|`` and the inclination ``atan2(−B_z, |B_xy|)`` (positive where the field points
down, the northern hemisphere). The site's values are the medians over the trajectories. Only
undisturbed recordings should be passed (no magnetic perturbations: there ``B`` is not constant),
and only fit recordings, never test ones.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from idol_lightning.data.trajectory import Trajectory


@dataclass(frozen=True)
class SiteFieldEstimate:
    """Per-trajectory fits and their medians: ``field_uT`` µT, ``inclination_deg`` deg."""

    field_uT: float
    inclination_deg: float
    per_file_field_uT: tuple[float, ...]
    per_file_inclination_deg: tuple[float, ...]
    names: tuple[str, ...]

    def describe(self) -> str:
        f, i = self.per_file_field_uT, self.per_file_inclination_deg
        return (f"{len(f)} files: field {self.field_uT:.1f} µT ({min(f):.1f}–{max(f):.1f}), inclination "
                f"{self.inclination_deg:.1f}° ({min(i):.1f}–{max(i):.1f})")


def fit_world_field(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """``(B, o)``: world field and hard iron (µT) fitted on ``traj``'s samples with finite truth."""
    if traj.q_gt is None:
        raise ValueError(f"{traj.meta.source}: no ground-truth orientation to fit the site field on")
    ok = np.isfinite(traj.q_gt).all(axis=1) & np.isfinite(traj.mag).all(axis=1)
    if ok.sum() < 10:
        raise ValueError(f"{traj.meta.source}: {int(ok.sum())} samples with finite truth and field, too few")
    world_to_device = Rotation.from_quat(traj.q_gt[ok], scalar_first=True).inv().as_matrix()  # (M, 3, 3)
    design = np.concatenate([world_to_device, np.broadcast_to(np.eye(3), world_to_device.shape)], axis=2)
    x, *_ = np.linalg.lstsq(design.reshape(-1, 6), traj.mag[ok].reshape(-1), rcond=None)
    return x[:3], x[3:]


def estimate_site_field(trajectories: list[Trajectory]) -> SiteFieldEstimate:
    """The site field from ``trajectories`` (undisturbed fit recordings; module docstring)."""
    if not trajectories:
        raise ValueError("no trajectories to estimate the site field on")
    fields, dips = [], []
    for traj in trajectories:
        b, _ = fit_world_field(traj)
        fields.append(float(np.linalg.norm(b)))
        dips.append(float(np.degrees(np.arctan2(-b[2], np.hypot(b[0], b[1])))))
    return SiteFieldEstimate(float(np.median(fields)), float(np.median(dips)), tuple(fields), tuple(dips),
                             tuple(t.meta.name for t in trajectories))
