"""The position methods' base: :class:`PositionMethod` and the initial pose every position method is given.

Every position method gets the same initial pose: its estimate starts at the ground truth's first
valid x-y position, and its orientation source is in (or was aligned at the start to) the ground
truth's frame (:mod:`idol_lightning.methods.orientation.sources`). So position estimates are scored as they
are (``align = "none"``), never re-aligned on the whole trajectory.

Built from ``conf/methods/position.yaml`` by
:func:`~idol_lightning.methods.registry.instantiate_methods` (a ``checkpoint: null``
is filled with the building's position checkpoint, kind ``"position"``).
"""
from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods.base import Method, MethodOutput
from idol_lightning.methods.orientation.sources import GroundTruthOrientation, OrientationSource


def initial_position(traj: Trajectory) -> tuple[int, np.ndarray]:
    """The first sample with a finite ground-truth x-y and that position (m): the initial pose every
    method is given."""
    if traj.p_gt is None:
        raise ValueError(f"{traj.meta.source}: no ground-truth position for the initial pose")
    finite = np.isfinite(traj.p_gt[:, :2]).all(axis=1)
    if not finite.any():
        raise ValueError(f"{traj.meta.source}: no finite ground-truth position")
    first = int(np.argmax(finite))
    return first, traj.p_gt[first, :2].astype(np.float64)


class PositionMethod(Method):
    """A method that estimates x-y positions from the IMU rotated by ``orientation`` (a source)."""

    align = "none"

    def __init__(self, orientation: Optional[OrientationSource] = None, name: Optional[str] = None) -> None:
        self.orientation = orientation if orientation is not None else GroundTruthOrientation()
        super().__init__(name)

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        if traj.p_gt is None:
            return "no ground-truth position for the initial pose (p_gt)"
        return self.orientation.unavailable(traj)

    @property
    def needs_tuning(self) -> bool:
        return self.orientation.needs_preparation

    def tune_on(self, trajectories: Sequence[Trajectory]) -> Optional[dict[str, Any]]:
        """Prepares the orientation source on held-out training trajectories (tuned EKF variants)."""
        self.orientation.prepare(trajectories)
        return None

    def __call__(self, traj: Trajectory) -> MethodOutput:
        out = super().__call__(traj)
        if out.pos is None:
            raise ValueError(f"{traj.meta.source}: position method '{self.name}' returned no position")
        return out
