"""Run a trained OrientNet (optionally fused with the gyro by the EKF) on canonical trajectories.

The checkpoint holds everything needed: the network's arguments, its weights and the
magnetometer calibrations of the data it was trained on (keyed ``<dataset>/building<k>``), or, for a
model trained with ``data.calibration=recording``, the options with which each new file is
calibrated from its own readings (:class:`~idol_lightning.calibration.per_recording.RecordingCalibrator`).

Three ways to run it, with the same results (to float rounding): one trajectory at a time
(:meth:`OrientationPredictor.orientnet`, :meth:`~OrientationPredictor.orientnet_ekf`), many
trajectories padded into one batch (:meth:`~OrientationPredictor.orientnet_ekf_many`, for offline
evaluation), and chunk by chunk on a live stream (:class:`OrientationStream`, batch 1). The network
runs over time in chunks of ``TIME_CHUNK`` steps with its LSTM state carried, so memory stays bounded
for long recordings; the EKF takes its fast no-gradient path (``filters/orientation_ekf.py``).

The full pipeline (paper Fig. 2: OrientNet + EKF → IMU rotated into the world frame → position net)
is :class:`PipelinePredictor`, built from an OrientNet and a position checkpoint (or one joint
checkpoint, :meth:`PipelinePredictor.from_joint_checkpoint`): whole trajectories
(:meth:`PipelinePredictor.predict`) or chunk by chunk (:class:`PipelineStream`), with the same results
to float rounding. :class:`PositionPredictor` is the position net alone.

Streams run their networks in ONNX Runtime by default (``backend="onnxruntime"``,
:mod:`~idol_lightning.onnx_inference`: exported on the first stream of a predictor, under a second);
``backend="torch"`` runs the torch modules. Both give the same outputs to float32 rounding.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch

from idol_lightning.calibration.checkpoint import DATAMODULE_STATE_KEY, calibration_for, checkpoint_calibrations  # noqa: F401
from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.calibration.per_recording import RecordingCalibrator
from idol_lightning.data.features import orientation_inputs, world_frame_inputs
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError
from idol_lightning.filters.orientation_ekf import OrientationEKF
from idol_lightning.models.covariance import covariance_from_cholesky
from idol_lightning.models.position_net import chain_windows
from idol_lightning.modules.joint_module import JointModule
from idol_lightning.modules.orientation_module import OrientationModule
from idol_lightning.modules.position_base import PositionTaskModule, load_position_module
from idol_lightning.onnx_inference import BACKENDS, OnnxOrientNet, OnnxRelativePositions, check_backend

JOINT_DATAMODULE_STATE_KEY = "JointDataModule"  # a joint checkpoint's calibrations (JointDataModule's state)
TIME_CHUNK = 2048  # steps per OrientNet call (bounds the LSTM's workspace for long recordings)


class OrientationPredictor:
    """OrientNet inference over whole trajectories (LSTM state carried through), CPU by default.

    Magnetometer calibration: per building from ``calibrations`` (keyed ``<dataset>/building<k>``),
    or, when ``recording`` is given, each trajectory from its own readings.
    """

    def __init__(self, module: OrientationModule, calibrations: dict[str, MagCalibration],
                 recording: Optional[RecordingCalibrator] = None) -> None:
        self.module = module.eval()
        self.calibrations = calibrations
        self.recording = recording
        self._onnx: Optional[OnnxOrientNet] = None

    @classmethod
    def from_checkpoint(cls, path: str | Path, map_location: str = "cpu") -> "OrientationPredictor":
        checkpoint = torch.load(path, map_location=map_location, weights_only=False)
        module = OrientationModule.load_from_checkpoint(path, map_location=map_location)
        try:
            calibrations, recording = checkpoint_calibrations(checkpoint)
        except DataError as err:
            raise DataError(path, err.problem) from None
        return cls(module, calibrations, recording)

    def calibration_for(self, traj: Trajectory) -> MagCalibration:
        """``traj``'s calibration (:func:`~idol_lightning.calibration.checkpoint.calibration_for`): its own
        in per-recording mode, else its building's (a model's only one when it has one)."""
        return calibration_for(traj, self.calibrations, self.recording)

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

    def orientnet_filtered(self, traj: Trajectory, ekf: torch.nn.Module,
                           calibration: Optional[MagCalibration] = None) -> tuple[np.ndarray, np.ndarray]:
        """OrientNet fused with the raw gyro by ``ekf``, any filter called as
        :class:`~idol_lightning.filters.orientation_ekf.OrientationEKF` is (e.g. a joint checkpoint's
        :class:`~idol_lightning.filters.gyro_bias_ekf.DifferentiableGyroBiasEKF`): ``q (N, 4)``, ``P (N, 3, 3)``."""
        with torch.no_grad():
            q_net, cov_net, _ = self.network([self.inputs(traj, calibration)])
            return self._fuse_batch([traj], q_net, cov_net, ekf)[0]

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
        are masked out of the EKF and dropped. Each trajectory is calibrated by :meth:`calibration_for`.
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
               r_scale: float = 1.0, init_sigma: float = 1.0, backend: str = BACKENDS[0]) -> "OrientationStream":
        """A :class:`OrientationStream` for one live recording; ``backend``: ``onnxruntime`` or ``torch``."""
        return OrientationStream(self, q_scale, calibration, r_scale, init_sigma, backend)

    def onnx(self) -> OnnxOrientNet:
        """OrientNet in ONNX Runtime at batch 1 (exported on the first call, then kept)."""
        if self._onnx is None:
            self._onnx = OnnxOrientNet(self.module.net)
        return self._onnx

    @torch.no_grad()
    def _orientnet_ekf_batch(self, trajectories: Sequence[Trajectory], q_scale: float,
                             calibrations: Sequence[Optional[MagCalibration]], r_scale: float = 1.0,
                             init_sigma: float = 1.0):
        q_net, cov_net, _ = self.network([self.inputs(t, c) for t, c in zip(trajectories, calibrations)])
        ekf = OrientationEKF(q_scale=q_scale, r_scale=r_scale, init_sigma=init_sigma)
        return self._fuse_batch(trajectories, q_net, cov_net, ekf)

    @staticmethod
    def _fuse_batch(trajectories: Sequence[Trajectory], q_net: torch.Tensor, cov_net: torch.Tensor,
                    ekf: torch.nn.Module) -> list[tuple[np.ndarray, np.ndarray]]:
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
    given one, else the first chunk's building's. ``backend``: the network in ONNX Runtime
    (``onnxruntime``) or torch (``torch``).
    """

    def __init__(self, predictor: OrientationPredictor, q_scale: float = 0.005,
                 calibration: Optional[MagCalibration] = None, r_scale: float = 1.0, init_sigma: float = 1.0,
                 backend: str = BACKENDS[0]) -> None:
        self.predictor = predictor
        self.calibration = calibration
        self.network = predictor.onnx() if check_backend(backend) == "onnxruntime" else self._torch_network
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
        q_net, cov_net, self._lstm_state = self.network(self.predictor.inputs(chunk, self.calibration),
                                                        self._lstm_state)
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

    def _torch_network(self, inputs: np.ndarray, state):
        return self.predictor.network([inputs], state)


def _dt(t: np.ndarray, t_previous: Optional[float] = None) -> torch.Tensor:
    """``dt (N,)`` s float32 with ``dt[k] = t_k − t_{k−1}``; the first is ``t_0 − t_previous`` (0 without one)."""
    return torch.from_numpy(np.diff(t, prepend=t[0] if t_previous is None else t_previous).astype(np.float32))


class PositionPredictor:
    """A trained position model (any :class:`~idol_lightning.modules.position_base.PositionTaskModule`:
    IDOL's position net, IONet, RoNIN, TLIO's network) on world-frame IMU, CPU by default.

    ``window`` (samples, ≥ 2) overrides the test-time window of models that chain windows (IDOL's
    ``test_window``: each window starts at the previous one's last sample, the BiLSTM state is not
    carried across windows, :func:`~idol_lightning.models.position_net.window_starts`).
    """

    def __init__(self, module: PositionTaskModule, window: Optional[int] = None) -> None:
        self.module = module.eval()
        if window is not None:
            if int(window) < 2:
                raise ValueError(f"PositionPredictor: window must be >= 2 samples, got {window}")
            if "test_window" not in module.hparams:
                raise ValueError(f"PositionPredictor: {type(module).__name__} has no test window to override")
            module.hparams.test_window = int(window)
        self.window = module.hparams.get("test_window")
        self._onnx: Optional[OnnxRelativePositions] = None

    @classmethod
    def from_checkpoint(cls, path: str | Path, window: Optional[int] = None,
                        map_location: str = "cpu") -> "PositionPredictor":
        """From a position checkpoint of any position module, or a joint one (its jointly fine-tuned position net)."""
        return cls(load_position_module(str(path), map_location), window)

    @torch.no_grad()
    def relative_positions(self, x: torch.Tensor, dt: torch.Tensor, backend: str = BACKENDS[0]) -> torch.Tensor:
        """The position net's window-relative positions ``(B, T, 2)`` m of world-frame windows
        ``x (B, T, 6)`` with ``dt (B, T)`` s, in ONNX Runtime (exported on the first call) or torch."""
        if check_backend(backend) == "torch":
            return self.module.net.relative_positions(x, dt)
        if self._onnx is None:
            self._onnx = OnnxRelativePositions(self.module.net, x.shape[-1])
        return self._onnx(x, dt)

    @torch.no_grad()
    def positions(self, traj: Trajectory, q: np.ndarray, start_xy: Sequence[float] = (0.0, 0.0),
                  heading0: float = 0.0) -> np.ndarray:
        """World x-y ``(N, 2)`` m (float64) of ``traj`` rotated into the world frame by ``q (N, 4)``
        (device → world), starting at ``start_xy`` m at the first sample; ``heading0`` rad the initial
        walking direction, for models that integrate heading changes (IONet)."""
        x = torch.from_numpy(world_frame_inputs(traj, q))
        pos = self.module.trajectory_positions(x, _dt(traj.t), torch.zeros(2), heading0=heading0)
        return pos.double().numpy() + np.asarray(start_xy, dtype=np.float64)


@dataclass
class PipelineOutput:
    """What the pipeline gives for some samples of one recording.

    ``q (n, 4)`` device → world (scalar first) and the EKF state covariance ``P (n, 3, 3)`` rad² for
    the samples given; ``pos (m, 2)`` world x-y in m (float64) at times ``pos_t (m,)`` s for samples
    ``pos_index .. pos_index + m − 1`` of the recording (counted from its first sample), which may lag
    the samples given (:class:`PipelineStream`).
    """

    q: np.ndarray
    P: np.ndarray
    pos: np.ndarray
    pos_t: np.ndarray
    pos_index: int


class PipelinePredictor:
    """The full IDOL pipeline: OrientNet + quaternion EKF (``q_scale`` rad² per step, ``r_scale``,
    ``init_sigma`` rad: :meth:`OrientationPredictor.orientnet_ekf`), the IMU rotated into the world
    frame by that orientation (:func:`~idol_lightning.data.features.world_frame_inputs`), then the
    position net over chained windows (:class:`PositionPredictor`). ``ekf``: another filter in place
    of that EKF (a joint checkpoint's ``bias_gated`` one; whole recordings only, no streams);
    ``cov_scale``: factor on the EKF's ``P``."""

    def __init__(self, orientation: OrientationPredictor, position: PositionPredictor, q_scale: float = 0.005,
                 r_scale: float = 1.0, init_sigma: float = 1.0, ekf: Optional[torch.nn.Module] = None,
                 cov_scale: float = 1.0) -> None:
        self.orientation, self.position = orientation, position
        self.q_scale, self.r_scale, self.init_sigma = q_scale, r_scale, init_sigma
        self.ekf, self.cov_scale = ekf, float(cov_scale)

    @classmethod
    def from_checkpoints(cls, orientation_checkpoint: str | Path, position_checkpoint: str | Path,
                         window: Optional[int] = None, q_scale: float = 0.005, r_scale: float = 1.0,
                         init_sigma: float = 1.0, map_location: str = "cpu") -> "PipelinePredictor":
        """From an OrientNet checkpoint (with its magnetometer calibrations) and a position checkpoint;
        ``window``: the position net's test window in samples (default: the checkpoint's)."""
        return cls(OrientationPredictor.from_checkpoint(orientation_checkpoint, map_location),
                   PositionPredictor.from_checkpoint(position_checkpoint, window, map_location),
                   q_scale, r_scale, init_sigma)

    @classmethod
    def from_joint_checkpoint(cls, path: str | Path, window: Optional[int] = None,
                              map_location: str = "cpu") -> "PipelinePredictor":
        """From one :class:`~idol_lightning.modules.joint_module.JointModule` checkpoint (IDOL fine-tuned
        end to end): its OrientNet, EKF settings, position net and the magnetometer calibrations of its
        data module (key ``JointDataModule``)."""
        module = load_position_module(str(path), map_location)
        if not isinstance(module, JointModule):
            raise ValueError(f"{path}: a {type(module).__name__} checkpoint, not a JointModule one "
                             f"(python train.py +experiment=idol_joint ...)")
        checkpoint = torch.load(path, map_location=map_location, weights_only=False)
        try:
            calibrations, recording = checkpoint_calibrations(checkpoint, JOINT_DATAMODULE_STATE_KEY)
        except DataError as err:
            raise DataError(path, err.problem) from None
        hp = module.hparams
        ekf = None if isinstance(module.ekf, OrientationEKF) else module.ekf
        return cls(OrientationPredictor(OrientationModule(net=module.orientnet), calibrations, recording),
                   PositionPredictor(module, window), hp.q_scale, hp.r_scale, hp.init_sigma, ekf,
                   hp.get("cov_scale", 1.0))

    def predict(self, traj: Trajectory, start_xy: Sequence[float] = (0.0, 0.0),
                calibration: Optional[MagCalibration] = None) -> PipelineOutput:
        """The whole recording at once; positions start at ``start_xy`` m (world x-y) at its first sample."""
        if self.ekf is None:
            q, P = self.orientation.orientnet_ekf(traj, self.q_scale, calibration, self.r_scale, self.init_sigma)
        else:
            q, P = self.orientation.orientnet_filtered(traj, self.ekf, calibration)
        return PipelineOutput(q, self.cov_scale * P, self.position.positions(traj, q, start_xy), np.asarray(traj.t), 0)

    def stream(self, start_xy: Sequence[float] = (0.0, 0.0), calibration: Optional[MagCalibration] = None,
               backend: str = BACKENDS[0]) -> "PipelineStream":
        """A :class:`PipelineStream` for one live recording starting at ``start_xy`` m; ``backend``:
        the networks in ONNX Runtime (``onnxruntime``) or torch (``torch``)."""
        return PipelineStream(self, start_xy, calibration, backend)


class PipelineStream:
    """The full pipeline on one recording arriving chunk by chunk (batch 1; chunks of any size, e.g.
    1 s = 100 samples); the concatenated outputs equal :meth:`PipelinePredictor.predict` on the whole
    recording to float rounding.

    The OrientNet LSTM and EKF states are carried across chunks (:class:`OrientationStream`), so each
    chunk's orientations come back at once. The world-frame features are buffered until a window of
    ``window`` samples (the position predictor's test window) is complete; windows share one sample as
    in :func:`~idol_lightning.models.position_net.window_starts`, and the BiLSTM state is not carried
    across them. When a push completes windows, their chained positions are returned; :meth:`flush`
    at the end of the recording returns the last, partial window's.

    Latency: the BiLSTM is bidirectional, so a window's positions are final only when its last sample
    has arrived: a sample's position comes up to ``window − 1`` samples late (at 100 Hz, 19.99 s for
    the 2000-sample training length; the paper drops the length back down after the curriculum to cut
    this latency, which is what a short ``window`` such as 100 samples, ≈ 1 s, does). Positions come
    in bursts of ``window − 1`` samples (the first window: ``window``).
    """

    def __init__(self, pipeline: PipelinePredictor, start_xy: Sequence[float] = (0.0, 0.0),
                 calibration: Optional[MagCalibration] = None, backend: str = BACKENDS[0]) -> None:
        if pipeline.ekf is not None:
            raise ValueError(f"PipelineStream: streams run the paper's EKF only; this pipeline's filter is "
                             f"{pipeline.ekf!r} (use PipelinePredictor.predict on whole recordings)")
        self.pipeline = pipeline
        self.backend = check_backend(backend)
        self.window = pipeline.position.window
        self.start_xy = np.asarray(start_xy, dtype=np.float64)
        self.orientation = OrientationStream(pipeline.orientation, pipeline.q_scale, calibration,
                                             pipeline.r_scale, pipeline.init_sigma, backend)
        # The samples of the window being filled: world-frame [a_lin, ω] (k, 6), dt (k,) s, t (k,) s.
        self._x = torch.zeros(0, 6)
        self._dt = torch.zeros(0)
        self._t = np.zeros(0)
        self._first = 0  # index in the recording of the buffer's first sample
        self._emitted = 0  # samples whose positions have been returned
        self._offset = torch.zeros(2)  # m, chained position of the buffer's first sample relative to start_xy
        self._t_last: Optional[float] = None
        self._flushed = False

    @torch.no_grad()
    def push(self, chunk: Trajectory) -> PipelineOutput:
        """The next samples (``chunk.t`` after the previous chunk's): their ``q``, ``P``, and the
        positions of the windows they complete (possibly none)."""
        if self._flushed:
            raise ValueError(f"{chunk.meta.source}: the stream was flushed; start a new one for new data")
        q, P = self.orientation.push(chunk)
        P = self.pipeline.cov_scale * P
        self._x = torch.cat([self._x, torch.from_numpy(world_frame_inputs(chunk, q))])
        self._dt = torch.cat([self._dt, _dt(chunk.t, self._t_last)])
        self._t = np.concatenate([self._t, chunk.t])
        self._t_last = float(chunk.t[-1])
        W = self.window
        complete = (len(self._t) - W) // (W - 1) + 1 if len(self._t) >= W else 0
        if not complete:
            return PipelineOutput(q, P, *self._no_positions())
        starts = [k * (W - 1) for k in range(complete)]
        relative = self.pipeline.position.relative_positions(
            torch.stack([self._x[s:s + W] for s in starts]), torch.stack([self._dt[s:s + W] for s in starts]),
            self.backend)
        end = starts[-1] + W
        return PipelineOutput(q, P, *self._emit(chain_windows(list(relative), starts, end, self._offset), end))

    @torch.no_grad()
    def flush(self) -> PipelineOutput:
        """End of the recording: the positions of the last, partial window (none when the last window
        ended on the last sample). No orientations (``q``, ``P`` have 0 rows); the stream is closed."""
        self._flushed = True
        no_q, no_P = np.zeros((0, 4)), np.zeros((0, 3, 3))
        if len(self._t) == 0 or self._emitted == self._first + len(self._t):
            return PipelineOutput(no_q, no_P, *self._no_positions())
        relative = self.pipeline.position.relative_positions(self._x[None], self._dt[None], self.backend)[0]
        return PipelineOutput(no_q, no_P, *self._emit(relative + self._offset, len(self._t)))

    def _no_positions(self) -> tuple[np.ndarray, np.ndarray, int]:
        return np.zeros((0, 2)), np.zeros(0), self._emitted

    def _emit(self, chained: torch.Tensor, end: int) -> tuple[np.ndarray, np.ndarray, int]:
        """Return the not yet returned ones of the buffer's first ``end`` samples, whose chained
        positions are ``chained (end, 2)``; keep the buffer from its sample ``end − 1`` on (the next
        window's first)."""
        skip = self._emitted - self._first  # 1 when the buffer's first sample ended the previous window
        pos = chained[skip:].double().numpy() + self.start_xy
        out = pos, self._t[skip:end].copy(), self._emitted
        self._emitted = self._first + end
        self._offset = chained[-1].clone()
        self._x, self._dt, self._t = self._x[end - 1:], self._dt[end - 1:], self._t[end - 1:]
        self._first += end - 1
        return out
