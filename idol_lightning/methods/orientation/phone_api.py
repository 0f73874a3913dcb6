"""The phone's own orientation (CoreMotion on the IDOL iPhones; the simulator's causal VQF) as a method."""
from __future__ import annotations

from typing import Optional

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods.base import MethodOutput
from idol_lightning.methods.orientation.base import OrientationMethod


class ApiMethod(OrientationMethod):
    """The phone's own estimate (CoreMotion), ``traj.q_api``, in its own reference frame."""

    name = "api"
    align = "heading"

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        return None if traj.q_api is not None else "the trajectory has no API orientation (q_api)"

    def estimate(self, traj: Trajectory) -> MethodOutput:
        return MethodOutput(q=traj.q_api)
