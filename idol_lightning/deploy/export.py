"""``idol-export``: a trained pipeline as a folder a device app or another language can run.

The folder (:func:`export_pipeline`; its ``README.md`` is :func:`readme_text`):

- ``orientnet.onnx``: OrientNet with ``Σ = L Lᵀ`` formed, at batch 1, time dynamic;
- ``position_net.onnx``: IDOL's position net, window-relative positions (batch and time dynamic);
  absent for an orientation-only export;
- ``ekf.json``: the quaternion EKF's settings (``filters/orientation_ekf.py``);
- ``calibration.json``: the magnetometer calibration as the checkpoint records it (per building, or
  the per-recording calibration's options);
- ``pipeline.json``: the window, the rate, whether OrientNet reads the magnetometer, the source.

The networks are exported by the streaming path's exporter
(:func:`~idol_lightning.onnx_inference.export_onnx`, via :class:`~idol_lightning.onnx_inference.OnnxOrientNet`
and :class:`~idol_lightning.onnx_inference.OnnxRelativePositions`). :class:`ExportedPipeline` runs a
folder with ONNX Runtime, numpy and the project's EKF: the reference of what a consumer computes,
equal to :meth:`~idol_lightning.inference.PipelinePredictor.predict` (``tests/test_export.py``).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch

from idol_lightning.calibration.checkpoint import calibration_for
from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.calibration.per_recording import RecordingCalibrator
from idol_lightning.config_schema import ConfigError
from idol_lightning.data.features import orientation_inputs, world_frame_inputs
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError
from idol_lightning.filters.orientation_ekf import OrientationEKF
from idol_lightning.inference import OrientationPredictor, PipelineOutput, PipelinePredictor
from idol_lightning.modules.position_module import trajectory_positions
from idol_lightning.onnx_inference import OnnxOrientNet, OnnxRelativePositions

FORMAT_VERSION = 1
ORIENTNET_FILE, POSITION_FILE = "orientnet.onnx", "position_net.onnx"
EKF_FILE, CALIBRATION_FILE, PIPELINE_FILE, README_FILE = "ekf.json", "calibration.json", "pipeline.json", "README.md"
RATE_HZ = 100.0


def _write_json(path: Path, value: dict) -> Path:
    path.write_text(json.dumps(value, indent=2) + "\n")
    return path


def calibration_json(orientation: OrientationPredictor) -> dict:
    """The calibration as the checkpoint records it: ``{"mode": "building", "calibrations": {key:
    {offset µT, matrix 1/µT, field_strength_uT}}}`` or ``{"mode": "recording", "recording": options}``."""
    if orientation.recording is not None:
        return {"mode": "recording", "recording": orientation.recording.to_dict()}
    return {"mode": "building", "calibrations": {k: c.to_dict() for k, c in sorted(orientation.calibrations.items())}}


def export_pipeline(orientation: OrientationPredictor, out_dir: Path, position: Optional[PipelinePredictor] = None,
                    q_scale: float = 0.005, r_scale: float = 1.0, init_sigma: float = 1.0,
                    source: Optional[dict] = None) -> dict[str, Path]:
    """Write the export folder (module docstring) to ``out_dir``; returns the written files by role.

    ``position``: the full pipeline (its EKF settings win over ``q_scale`` …); None exports
    OrientNet + EKF only. Only IDOL's position net (``relative_positions`` over chained windows) exports.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if position is not None:
        q_scale, r_scale, init_sigma = position.q_scale, position.r_scale, position.init_sigma
        net = position.position.module.net
        if not hasattr(net, "relative_positions") or position.position.window is None:
            raise ConfigError(f"{type(position.position.module).__name__}: only IDOL's position net (chained "
                              f"windows of window-relative positions) exports to ONNX")
    files = {"orientnet": out_dir / ORIENTNET_FILE}
    files["orientnet"].write_bytes(OnnxOrientNet(orientation.module.net).model)
    window = None
    if position is not None:
        files["position"] = out_dir / POSITION_FILE
        files["position"].write_bytes(OnnxRelativePositions(position.position.module.net).model)
        window = int(position.position.window)
    files["ekf"] = _write_json(out_dir / EKF_FILE, {"q_scale": float(q_scale), "r_scale": float(r_scale),
                                                    "init_sigma": float(init_sigma), "transport_covariance": False})
    files["calibration"] = _write_json(out_dir / CALIBRATION_FILE, calibration_json(orientation))
    files["pipeline"] = _write_json(out_dir / PIPELINE_FILE, {
        "format_version": FORMAT_VERSION, "rate_hz": RATE_HZ, "window": window,
        "magnetometer": bool(orientation.module.net.magnetometer), "gravity_m_s2": 9.80665,
        "source": source or {}})
    files["readme"] = out_dir / README_FILE
    files["readme"].write_text(readme_text(window, bool(orientation.module.net.magnetometer)))
    return files


class ExportedPipeline:
    """An export folder run with ONNX Runtime: :meth:`predict` is
    :meth:`~idol_lightning.inference.PipelinePredictor.predict` (``pos`` None without a position net)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        pipeline = self._json(PIPELINE_FILE)
        if pipeline.get("format_version") != FORMAT_VERSION:
            raise DataError(self.folder / PIPELINE_FILE, f"format_version {pipeline.get('format_version')!r}; this "
                                                         f"version reads {FORMAT_VERSION}")
        self.window: Optional[int] = pipeline.get("window")
        self.magnetometer = bool(pipeline.get("magnetometer", True))
        self.source = pipeline.get("source", {})
        self.ekf = self._json(EKF_FILE)
        calibration = self._json(CALIBRATION_FILE)
        self.recording = (RecordingCalibrator.from_dict(calibration["recording"])
                          if calibration.get("mode") == "recording" else None)
        self.calibrations = {k: MagCalibration.from_dict(v) for k, v in calibration.get("calibrations", {}).items()}
        self.orientnet = OnnxOrientNet.load(self._file(ORIENTNET_FILE))
        self.position = OnnxRelativePositions.load(self._file(POSITION_FILE)) if self.window else None

    def _file(self, name: str) -> str:
        path = self.folder / name
        if not path.is_file():
            raise FileNotFoundError(f"{path}: not found; is {self.folder} a folder written by idol-export?")
        return str(path)

    def _json(self, name: str) -> dict:
        path = Path(self._file(name))
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise DataError(path, f"not valid JSON: {err}") from err

    def calibration_for(self, traj: Trajectory) -> MagCalibration:
        """As :meth:`~idol_lightning.inference.OrientationPredictor.calibration_for`."""
        try:
            return calibration_for(traj, self.calibrations, self.recording)
        except KeyError:
            key = f"{traj.meta.dataset}/building{traj.meta.building}"
            raise DataError(traj.meta.source, f"no calibration for {key}; {self.folder / CALIBRATION_FILE} has "
                                              f"{sorted(self.calibrations)}") from None

    @torch.no_grad()
    def predict(self, traj: Trajectory, start_xy: Sequence[float] = (0.0, 0.0),
                calibration: Optional[MagCalibration] = None) -> PipelineOutput:
        """OrientNet (ONNX) → EKF → world frame → position net (ONNX) over chained windows."""
        calibration = calibration or self.calibration_for(traj)
        inputs = np.nan_to_num(orientation_inputs(traj, np.asarray(calibration.apply(traj.mag))))
        q_net, cov_net, _ = self.orientnet(inputs)
        ekf = OrientationEKF(q_scale=self.ekf["q_scale"], r_scale=self.ekf["r_scale"],
                             init_sigma=self.ekf["init_sigma"])
        q, P = OrientationPredictor._fuse_batch([traj], q_net, cov_net, ekf)[0]
        pos = None
        if self.position is not None:
            x = torch.from_numpy(world_frame_inputs(traj, q))
            dt = torch.from_numpy(np.diff(traj.t, prepend=traj.t[0]).astype(np.float32))
            pos = trajectory_positions(self.position, x, dt, torch.zeros(2), self.window).double().numpy()
            pos = pos + np.asarray(start_xy, dtype=np.float64)
        return PipelineOutput(q, P, pos, np.asarray(traj.t), 0)


def readme_text(window: Optional[int], magnetometer: bool) -> str:
    """The export folder's README: every input and output with its shape, unit and frame."""
    position = (f"""
## position_net.onnx (window {window} samples)

Inputs: `x` float32 (B, T, 6) = world-frame `[a_lin (m/s²), ω (rad/s)]` with
`a_lin = R(q)·a − (0, 0, 9.80665)` and `ω_world = R(q)·ω`, `q` the EKF orientation;
`dt` float32 (B, T) s, `dt[k] = t_k − t_(k−1)`, 0 for a recording's first sample.
Output: `relative` float32 (B, T, 2) m, world x-y relative to each window's first sample.

Windows: starts 0, W−1, 2(W−1), … (W = {window}); consecutive windows share one sample; the last,
shorter window runs alone (no padding). Chain them: window k's positions plus the chained position
of its first sample (the previous window's last); the first window starts at the known start
position. The BiLSTM state is not carried across windows.
""" if window else "\nNo position net: this export estimates orientation only.\n")
    return f"""# IDOL pipeline export

Written by `idol-export` (idol-lightning). Inputs are one phone recording at 100 Hz in the phone
frame (x right, y up the screen, z out of it): `a` specific force m/s² (+9.81 on the axis pointing
up at rest), `ω` rad/s, `m` raw magnetometer µT. Quaternions are scalar first (w, x, y, z), device
→ world, world z up. `pipeline.json` holds the window, the rate and the source checkpoints.

## Magnetometer calibration (calibration.json)

`m_cal = matrix · (m − offset)` (offset µT, matrix 1/µT, on the unit sphere). `mode: building`:
one calibration per `<dataset>/building<k>` (a model with one applies it everywhere; it belongs to
the phone it was fitted on); `mode: recording`: each recording is calibrated from its own readings
with these options (`idol_lightning/calibration/per_recording.py`).
OrientNet {'reads' if magnetometer else 'ignores'} the magnetometer columns.

## orientnet.onnx

Inputs: `x` float32 (1, T, 9) = `[a / 9.80665, ω (rad/s), m_cal]` (non-finite values set to 0);
`h`, `c` float32 (layers, 1, hidden): the LSTM state, zeros at the start of a recording, then the
previous call's `h_out`, `c_out` (chunks of any length give the same result as one call).
Outputs: `q` (1, T, 4) unit quaternion device → world; `cov` (1, T, 3, 3) rad², the covariance of
its error in the tangent space (`q_true = q ⊞ δ`, δ in the device frame); `h_out`, `c_out`.

## EKF (ekf.json)

State: orientation `x` and its error covariance `P` (3×3, rad²). Step 0: the prior `x = q_0`,
`P = init_sigma² I`, updated with measurement 0. Step k ≥ 1: predict `x ← x ⊗ exp(ω_k dt_k / 2)`
(renormalised), `P ← P + q_scale·I`; update with `R_k = r_scale·cov_k`: `K = P (P + R_k)⁻¹`,
`x ← x ⊞ K (q_k ⊟ x)`, `P ← (I − K) P (I − K)ᵀ + K R_k Kᵀ` (symmetrised), where
`q ⊞ δ = q ⊗ exp(δ/2)` and `q_a ⊟ q_b = 2 log(q_b⁻¹ ⊗ q_a)`.
{position}"""
