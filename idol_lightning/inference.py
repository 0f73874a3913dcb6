"""Run a trained OrientNet (optionally fused with the gyro by the EKF) on canonical trajectories.

The checkpoint holds everything needed: the network's arguments, its weights and the
magnetometer calibrations of the data it was trained on (keyed ``<dataset>/building<k>``).

Three ways to run it, with the same results (to float rounding): one trajectory at a time
(:meth:`OrientationPredictor.orientnet`, :meth:`~OrientationPredictor.orientnet_ekf`), many
trajectories padded into one batch (:meth:`~OrientationPredictor.orientnet_ekf_many`, for offline
evaluation), and chunk by chunk on a live stream (:class:`OrientationStream`, batch 1). The network
runs over time in chunks of ``TIME_CHUNK`` steps with its LSTM state carried, so memory stays bounded
for long recordings; the EKF takes its fast no-gradient path (``filters/orientation_ekf.py``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch

from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.data.features import orientation_inputs
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.filters.orientation_ekf import OrientationEKF
from idol_lightning.models.covariance import covariance_from_cholesky
from idol_lightning.modules.orientation_module import OrientationModule

DATAMODULE_STATE_KEY = "OrientationDataModule"
TIME_CHUNK = 2048  # steps per OrientNet call (bounds the LSTM's workspace for long recordings)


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

    def inputs(self, traj: Trajectory, calibration: Optional[MagCalibration] = None) -> np.ndarray:
        """OrientNet's input ``(N, 9)`` float32 for ``traj`` (non-finite values set to 0)."""
        if len(traj) == 0:
            raise ValueError(f"{traj.meta.source}: trajectory is empty")
        calibration = calibration or self.calibration_for(traj)
        return np.nan_to_num(orientation_inputs(traj, np.asarray(calibration.apply(traj.mag))))

    @torch.no_grad()
    def network(self, inputs: Sequence[np.ndarray], state=None):
        """OrientNet over a batch of inputs ``(N_b, 9)``, zero-padded at the end to ``N = max N_b``.

        Returns ``q (B, N, 4)`` and ``Σ (B, N, 3, 3)`` rad² (float64 tensors; padded steps are the
        network's output on zeros) and the final LSTM state (pass it back to continue the batch).
        """
        B, N = len(inputs), max(len(a) for a in inputs)
        x = torch.zeros(B, N, inputs[0].shape[1])
        for b, a in enumerate(inputs):
            x[b, : len(a)] = torch.from_numpy(a)
        q = torch.empty(B, N, 4, dtype=torch.float64)
        cov = torch.empty(B, N, 3, 3, dtype=torch.float64)
        for start in range(0, N, TIME_CHUNK):
            chunk = slice(start, start + TIME_CHUNK)
            q_chunk, chol, state = self.module.net(x[:, chunk], state)
            q[:, chunk] = q_chunk
            cov[:, chunk] = covariance_from_cholesky(chol)
        return q, cov, state

    def orientnet(self, traj: Trajectory, calibration: Optional[MagCalibration] = None):
        """OrientNet alone: ``q (N, 4)`` device → world and covariance ``Σ (N, 3, 3)`` rad²."""
        q, cov, _ = self.network([self.inputs(traj, calibration)])
        return q[0].numpy(), cov[0].numpy()

    def orientnet_ekf(self, traj: Trajectory, q_scale: float = 0.005,
                      calibration: Optional[MagCalibration] = None, r_scale: float = 1.0, init_sigma: float = 1.0):
        """OrientNet fused with the raw gyro by the quaternion EKF: ``q (N, 4)``, state ``P (N, 3, 3)``.

        ``q_scale`` (rad² per step), ``r_scale`` and ``init_sigma`` (rad, the prior's σ about the first
        OrientNet output) are the EKF's (``filters/orientation_ekf.py``).
        """
        return self._orientnet_ekf_batch([traj], q_scale, [calibration], r_scale, init_sigma)[0]

    @torch.no_grad()
    def fuse(self, traj: Trajectory, q_net: np.ndarray, cov_net: np.ndarray, q_scale: float = 0.005,
             r_scale: float = 1.0, init_sigma: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """The EKF alone on OrientNet's outputs ``q_net (N, 4)``, ``cov_net (N, 3, 3)`` for ``traj``
        (from :meth:`orientnet`), so several EKF settings can share one network pass."""
        ekf = OrientationEKF(q_scale=q_scale, r_scale=r_scale, init_sigma=init_sigma)
        return self._fuse_batch([traj], torch.from_numpy(np.asarray(q_net))[None],
                                torch.from_numpy(np.asarray(cov_net))[None], ekf)[0]

    def orientnet_ekf_many(self, trajectories: Sequence[Trajectory], q_scale: float = 0.005,
                           batch_size: int = 64, r_scale: float = 1.0,
                           init_sigma: float = 1.0) -> list[tuple[np.ndarray, np.ndarray]]:
        """:meth:`orientnet_ekf` for many trajectories at once: ``[(q (N_i, 4), P (N_i, 3, 3)), ...]``
        in the order given.

        Trajectories of similar length are padded into batches of up to ``batch_size``; padded steps
        are masked out of the EKF and dropped. Each trajectory uses its own building's calibration.
        """
        if batch_size < 1:
            raise ValueError(f"orientnet_ekf_many: batch_size must be >= 1, got {batch_size}")
        order = sorted(range(len(trajectories)), key=lambda i: len(trajectories[i]))
        results: list = [None] * len(trajectories)
        for start in range(0, len(order), batch_size):
            group = order[start:start + batch_size]
            outputs = self._orientnet_ekf_batch([trajectories[i] for i in group], q_scale, [None] * len(group),
                                                r_scale, init_sigma)
            for i, out in zip(group, outputs):
                results[i] = out
        return results

    def stream(self, q_scale: float = 0.005, calibration: Optional[MagCalibration] = None,
               r_scale: float = 1.0, init_sigma: float = 1.0) -> "OrientationStream":
        """A :class:`OrientationStream` for one live recording."""
        return OrientationStream(self, q_scale, calibration, r_scale, init_sigma)

    @torch.no_grad()
    def _orientnet_ekf_batch(self, trajectories: Sequence[Trajectory], q_scale: float,
                             calibrations: Sequence[Optional[MagCalibration]], r_scale: float = 1.0,
                             init_sigma: float = 1.0):
        q_net, cov_net, _ = self.network([self.inputs(t, c) for t, c in zip(trajectories, calibrations)])
        ekf = OrientationEKF(q_scale=q_scale, r_scale=r_scale, init_sigma=init_sigma)
        return self._fuse_batch(trajectories, q_net, cov_net, ekf)

    @staticmethod
    def _fuse_batch(trajectories: Sequence[Trajectory], q_net: torch.Tensor, cov_net: torch.Tensor,
                    ekf: OrientationEKF) -> list[tuple[np.ndarray, np.ndarray]]:
        """``ekf`` over padded network outputs ``(B, N, ...)`` of ``trajectories``; padding masked and dropped."""
        B, N = q_net.shape[:2]
        gyr = torch.zeros(B, N, 3, dtype=torch.float64)
        dt = torch.zeros(B, N, dtype=torch.float64)
        used = torch.zeros(B, N, dtype=torch.bool)
        for b, traj in enumerate(trajectories):
            n = len(traj)
            gyr[b, :n] = torch.from_numpy(np.asarray(traj.gyr, dtype=np.float64))
            dt[b, :n] = torch.from_numpy(np.diff(traj.t, prepend=traj.t[0]))
            used[b, :n] = True
        q, P = ekf(gyr, dt, q_net, cov_net, update_mask=used)
        return [(q[b, : len(t)].numpy().copy(), P[b, : len(t)].numpy().copy()) for b, t in enumerate(trajectories)]


class OrientationStream:
    """OrientNet + EKF on one recording arriving chunk by chunk (batch 1, e.g. 1 s = 100 samples).

    The LSTM state and the EKF state are carried from chunk to chunk, so the concatenated outputs
    equal :meth:`OrientationPredictor.orientnet_ekf` on the whole recording. The calibration is the
    given one, else the first chunk's building's.
    """

    def __init__(self, predictor: OrientationPredictor, q_scale: float = 0.005,
                 calibration: Optional[MagCalibration] = None, r_scale: float = 1.0, init_sigma: float = 1.0) -> None:
        self.predictor = predictor
        self.calibration = calibration
        self.ekf = OrientationEKF(q_scale=q_scale, r_scale=r_scale, init_sigma=init_sigma)
        self._lstm_state = None
        self._x: Optional[torch.Tensor] = None  # (1, 4) EKF orientation at the last sample
        self._P: Optional[torch.Tensor] = None  # (1, 3, 3)
        self._t_last: Optional[float] = None

    @torch.no_grad()
    def push(self, chunk: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """Filter the next samples (``chunk.t`` after the previous chunk's): ``q (n, 4)``, ``P (n, 3, 3)``."""
        if self._t_last is not None and len(chunk) and chunk.t[0] <= self._t_last:
            raise ValueError(f"{chunk.meta.source}: chunk starts at t = {chunk.t[0]} s, not after the "
                             f"previous chunk's last sample ({self._t_last} s)")
        self.calibration = self.calibration or self.predictor.calibration_for(chunk)
        q_net, cov_net, self._lstm_state = self.predictor.network(
            [self.predictor.inputs(chunk, self.calibration)], self._lstm_state)
        gyr = torch.from_numpy(np.asarray(chunk.gyr, dtype=np.float64))[None]
        dt = torch.from_numpy(np.diff(chunk.t, prepend=chunk.t[0] if self._x is None else self._t_last))[None]
        if self._x is None:
            q, P = self.ekf(gyr, dt, q_net, cov_net)
        else:
            # A leading masked sample holding the previous state: forward then propagates it by the
            # chunk's first gyro sample before the first update, exactly as within one recording.
            q, P = self.ekf(torch.cat([torch.zeros_like(gyr[:, :1]), gyr], 1),
                            torch.cat([torch.zeros_like(dt[:, :1]), dt], 1),
                            torch.cat([self._x[:, None], q_net], 1), torch.cat([self._P[:, None], cov_net], 1),
                            q0=self._x, P0=self._P,
                            update_mask=torch.arange(len(chunk) + 1)[None] > 0)
            q, P = q[:, 1:], P[:, 1:]
        self._x, self._P, self._t_last = q[:, -1], P[:, -1], float(chunk.t[-1])
        return q[0].numpy(), P[0].numpy()
