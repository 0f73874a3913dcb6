"""A trained position network (IDOL's position net, IONet, RoNIN-LSTM / TCN / ResNet) as a position method."""
from __future__ import annotations

import functools
from typing import Optional

import numpy as np
import torch

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods.base import MethodOutput
from idol_lightning.methods.orientation.base import IDENTITY
from idol_lightning.methods.orientation.sources import OrientationSource
from idol_lightning.methods.position.base import PositionMethod, initial_position
from idol_lightning.modules.position_base import initial_heading


class LearnedPositionMethod(PositionMethod):
    """A trained position network on the IMU rotated by the orientation source: any position module's
    checkpoint (:mod:`idol_lightning.modules.position_base`: IDOL's position net, IONet, RoNIN-LSTM /
    TCN / ResNet). ``test_window`` overrides the window of models that chain windows (IDOL's; default
    the checkpoint's). The output also carries the source's orientation, so the prediction file holds
    the full 5-D pose."""

    needs_checkpoint = "position"

    def __init__(self, checkpoint: str, orientation: Optional[OrientationSource] = None,
                 test_window: Optional[int] = None, name: Optional[str] = None) -> None:
        if not checkpoint:
            raise ValueError("LearnedPositionMethod: a position checkpoint path is required")
        self.checkpoint = str(checkpoint)
        self.test_window = test_window
        super().__init__(orientation, name)

    @functools.cached_property
    def predictor(self):
        """The trained position net (``inference.PositionPredictor``), loaded on first use (CPU)."""
        from idol_lightning.inference import PositionPredictor

        return PositionPredictor.from_checkpoint(self.checkpoint, window=self.test_window)

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q = self.orientation(traj)
        first, start = initial_position(traj)
        heading0 = initial_heading(torch.from_numpy(np.nan_to_num(traj.p_gt[:, :2])),
                                   torch.from_numpy(np.isfinite(traj.p_gt[:, :2]).all(axis=1)))
        pos = self.predictor.positions(traj, q, heading0=heading0)
        pos = pos - pos[first] + start
        q_out = np.where(np.isfinite(q).all(axis=1, keepdims=True), q, IDENTITY)
        return MethodOutput(pos=pos, q=q_out)
