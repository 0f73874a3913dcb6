"""Run a trained OrientNet (optionally fused with the gyro by the EKF) on canonical trajectories.

The checkpoint holds everything needed: the network's arguments, its weights and the
magnetometer calibrations of the data it was trained on (keyed ``<dataset>/building<k>``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import torch

from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.data.features import orientation_inputs
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.filters.orientation_ekf import OrientationEKF
from idol_lightning.models.covariance import covariance_from_cholesky
from idol_lightning.modules.orientation_module import OrientationModule

DATAMODULE_STATE_KEY = "OrientationDataModule"


class OrientationPredictor:
    """OrientNet inference over whole trajectories (LSTM state carried through), CPU by default."""

    def __init__(self, module: OrientationModule, calibrations: dict[str, MagCalibration]) -> None:
        self.module = module.eval()
        self.calibrations = calibrations

    @classmethod
    def from_checkpoint(cls, path: str | Path, map_location: str = "cpu") -> "OrientationPredictor":
        checkpoint = torch.load(path, map_location=map_location, weights_only=False)
        module = OrientationModule.load_from_checkpoint(path, map_location=map_location)
        state = checkpoint.get(DATAMODULE_STATE_KEY, {}).get("calibrations", {})
        if not state:
            raise ValueError(f"{path}: checkpoint has no magnetometer calibration (was it written by train.py?)")
        return cls(module, {k: MagCalibration.from_dict(v) for k, v in state.items()})

    def calibration_for(self, traj: Trajectory) -> MagCalibration:
        key = f"{traj.meta.dataset}/building{traj.meta.building}"
        if key in self.calibrations:
            return self.calibrations[key]
        if len(self.calibrations) == 1:  # e.g. a model trained in one building applied in another
            return next(iter(self.calibrations.values()))
        raise KeyError(f"{traj.meta.source}: no calibration for {key}; have {sorted(self.calibrations)}")

    @torch.no_grad()
    def orientnet(self, traj: Trajectory, calibration: Optional[MagCalibration] = None):
        """OrientNet alone: ``q (N, 4)`` device → world and covariance ``Σ (N, 3, 3)`` rad²."""
        calibration = calibration or self.calibration_for(traj)
        x = torch.from_numpy(np.nan_to_num(orientation_inputs(traj, np.asarray(calibration.apply(traj.mag)))))
        q, chol, _ = self.module.net(x[None])
        return q[0].double().numpy(), covariance_from_cholesky(chol[0]).double().numpy()

    @torch.no_grad()
    def orientnet_ekf(self, traj: Trajectory, q_scale: float = 0.005,
                      calibration: Optional[MagCalibration] = None):
        """OrientNet fused with the raw gyro by the quaternion EKF: ``q (N, 4)``, state ``P (N, 3, 3)``."""
        q_net, cov_net = self.orientnet(traj, calibration)
        ekf = OrientationEKF(q_scale=q_scale)
        dt = np.diff(traj.t, prepend=traj.t[0])
        q, P = ekf(torch.from_numpy(traj.gyr)[None], torch.from_numpy(dt)[None],
                   torch.from_numpy(q_net)[None], torch.from_numpy(cov_net)[None])
        return q[0].numpy(), P[0].numpy()
