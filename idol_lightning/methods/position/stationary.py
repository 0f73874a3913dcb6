"""The stationary reference: the estimate stays at the initial pose (no IMU used).

Not a method anyone would use; it gives a position table its scale where the space is small. In a
room a few metres across, a path that never leaves the start is off by the subject's distance from
the start, so its ATE bounds from above what a method must beat to have tracked anything, and its
D-RTE (m of error per metre of path) is about 1: the whole displacement is missed. Positions m in
the world x-y plane, the ground truth's first valid position (:func:`~.base.initial_position`).
"""
from __future__ import annotations

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods.base import MethodOutput
from idol_lightning.methods.position.base import PositionMethod, initial_position


class StationaryMethod(PositionMethod):
    """Every sample at the initial x-y position; the orientation source's output is kept for its RMSE column."""

    def estimate(self, traj: Trajectory) -> MethodOutput:
        start = initial_position(traj)[1]
        return MethodOutput(pos=np.repeat(start[None, :], len(traj), axis=0), q=self.orientation(traj))
