"""TLIO (Liu et al., RA-L 2020) as a position method: its network's window displacements fused with the
body-frame IMU by its stochastic-cloning EKF (:mod:`idol_lightning.filters.tlio_ekf`).

Per trajectory (:func:`tlio_trajectory`):

1. the IMU is rotated into the world frame by the configured orientation source (ground truth, API
   or learned; :func:`~idol_lightning.data.features.world_frame_inputs`) — the network's input;
2. the network (a :class:`~idol_lightning.modules.tlio_module.TlioModule` checkpoint) runs over 1-s
   windows every ``step`` samples (default the checkpoint's ``step``, 10 samples = 0.1 s, so the
   filter is updated at 10 Hz; TLIO: 20 Hz), giving each window's world-frame displacement and its
   diagonal covariance ``diag(exp(2û))`` (m²); windows holding a sample without a finite orientation
   or IMU reading give no measurement;
3. the EKF propagates with the raw device-frame IMU and is updated with those displacements (x-y-z,
   or x-y for a network trained without the height), a clone taken at every window start.

Measurement covariance scale: every sample interval lies in ``window / step`` overlapping windows
(10 with the defaults), whose errors are therefore strongly correlated, while the filter takes each
measurement as independent evidence: it would count each interval's error ``window / step`` times.
The filter's ``meas_cov_scale`` is therefore ``window / step`` unless ``ekf`` sets it (the
information of non-overlapping windows); :func:`tlio_position_nees` measures whether that is right
for a trained network.

Initial state: the filter starts at the initial pose, the first sample with a finite ground-truth
position (:func:`~idol_lightning.methods.position.base.initial_position`) where the orientation source is
finite too (the same sample unless the source has a gap there): position = the ground truth there
(x, y and z; z = 0 when not finite), attitude = the orientation source there, biases zero. Velocity:
the network's first displacement divided by its window's duration (m/s), the mean velocity over the
first second: the one velocity the deployed system knows at the start (zero would make the filter
dead-reckon the first second from rest while the subject may be walking); its prior σ
(``init_sigma_velocity``, 0.5 m/s) covers the gap between that mean and the velocity at the start.
Samples before the start keep the initial position and the source's orientation.

The method returns the filter's x-y positions and its orientation (device → world). ``filter:
false`` returns the network-only integration of the module's validation
(:meth:`~idol_lightning.modules.tlio_module.TlioModule.trajectory_positions`) and the source's
orientation: the ablation.

:func:`tlio_position_nees` reports the normalised estimation error squared of the filter's x-y
position over time on a list of (validation) trajectories with a checkpoint: for a consistent filter
it is χ²₂ distributed, mean 2.
"""
from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np
import torch
from scipy.stats import chi2

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.features import world_frame_inputs
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.filters.tlio_ekf import Displacements, TlioFilter, TlioInit, TlioStates, position_nees
from idol_lightning.methods.base import MethodOutput
from idol_lightning.methods.position.base import PositionMethod, initial_position
from idol_lightning.modules.tlio_module import TlioModule, window_starts
from idol_lightning.methods.orientation.sources import OrientationSource

log = logging.getLogger(__name__)

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _dt(t: np.ndarray) -> torch.Tensor:
    """``dt (N,)`` s float32 with ``dt[k] = t_k − t_{k−1}`` (``dt[0] = 0``), as the data module's."""
    return torch.from_numpy(np.diff(t, prepend=t[0]).astype(np.float32))


def tlio_trajectory(module: TlioModule, filt: TlioFilter, traj: Trajectory, q: np.ndarray,
                    step: int) -> tuple[int, TlioStates]:
    """Run TLIO on one trajectory (module doc): ``(k0, states)`` with ``states`` the filter's estimate
    at samples ``k0 .. N − 1``; ``q (N, 4)`` the orientation source's device → world, ``step`` the
    samples between window starts."""
    first, _ = initial_position(traj)
    usable = np.isfinite(q).all(axis=1) & np.isfinite(traj.p_gt[:, :2]).all(axis=1)
    usable[:first] = False
    if not usable.any():
        raise ValueError(f"{traj.meta.source}: no sample with both a finite ground-truth position and a finite "
                         f"orientation to start TLIO's filter at")
    k0 = int(np.argmax(usable))
    window = module.net.window
    n = len(traj) - k0
    if n < window:
        raise ValueError(f"{traj.meta.source}: {n} samples from the initial pose, fewer than the network's "
                         f"window of {window}")
    sl = slice(k0, None)
    x = torch.from_numpy(world_frame_inputs(traj, q)[sl])
    starts = window_starts(n, window, step)
    d_hat, log_sigma = module.displacements(x, starts)
    d_hat, log_sigma = d_hat.double().numpy(), log_sigma.double().numpy()
    starts = starts.numpy()
    bad = ~(np.isfinite(q[sl]).all(axis=1) & np.isfinite(traj.acc[sl]).all(axis=1)
            & np.isfinite(traj.gyr[sl]).all(axis=1))
    bad_before = np.concatenate([[0], np.cumsum(bad)])
    good = bad_before[starts + window] - bad_before[starts] == 0
    axes = module.axes
    cov = np.zeros((len(starts), axes, axes))
    cov[:, np.arange(axes), np.arange(axes)] = np.exp(2.0 * log_sigma[:, :axes])
    meas = Displacements(starts[good], starts[good] + window - 1, d_hat[good, :axes], cov[good])

    t = traj.t[sl]
    p0 = np.nan_to_num(traj.p_gt[k0].astype(np.float64))  # z = 0 when the height is not finite
    v0 = np.zeros(3)
    if len(starts) and good[0]:
        v0[:axes] = d_hat[0, :axes] / (t[window - 1] - t[0])
    init = TlioInit(q=q[k0] / np.linalg.norm(q[k0]), p=p0, v=v0)
    return k0, filt.run(t, traj.acc[sl], traj.gyr[sl], meas, init)


class TlioMethod(PositionMethod):
    """TLIO: a :class:`~idol_lightning.modules.tlio_module.TlioModule` checkpoint + its
    stochastic-cloning EKF, the network fed by any orientation source (module doc).

    Args:
        checkpoint: the TLIO position checkpoint (``+experiment=tlio_position``).
        orientation: the source that rotates the IMU into the world frame for the network.
        filter: True: the EKF's estimate; False: the network-only integration (ablation).
        step: samples between window starts, i.e. the filter's update period (default the
            checkpoint's ``step``: 10 samples, 0.1 s at 100 Hz).
        ekf: settings of :class:`~idol_lightning.filters.tlio_ekf.TlioFilter` (noise densities,
            prior σ's; units there); ``meas_cov_scale`` defaults to ``window / step`` (module doc).
        calibrate_nees: scale the network's covariance on the held-out training trajectories the
            table gives (:meth:`tune_on`, never test files) so that the filter's mean x-y position
            NEES there is 2, the value of a consistent filter: the network's errors are correlated
            over more than its window, which ``window / step`` does not capture.
    """

    needs_checkpoint = "position"

    def __init__(self, checkpoint: str, orientation: Optional[OrientationSource] = None, filter: bool = True,
                 step: Optional[int] = None, ekf: Optional[dict[str, Any]] = None, calibrate_nees: bool = False,
                 name: Optional[str] = None) -> None:
        if not checkpoint:
            raise ValueError("TlioMethod: a TLIO position checkpoint path is required")
        if step is not None and int(step) < 1:
            raise ConfigError(f"TlioMethod: step must be >= 1 sample, got {step}")
        self._ekf_options = dict(ekf or {})
        try:
            TlioFilter(**self._ekf_options)  # the settings are checked now, the filter built on first use
        except (TypeError, ValueError) as err:
            raise ConfigError(f"TlioMethod: ekf settings: {err}") from None
        self.checkpoint, self.filter = str(checkpoint), bool(filter)
        self._step = None if step is None else int(step)
        self.calibrate_nees = bool(calibrate_nees) and self.filter
        self.calibration: Optional[dict[str, Any]] = None
        super().__init__(orientation, name)

    @property
    def needs_tuning(self) -> bool:
        return self.calibrate_nees or super().needs_tuning

    def tune_on(self, trajectories: Sequence[Trajectory]) -> Optional[dict[str, Any]]:
        """Prepare the orientation source, then (``calibrate_nees``) set ``meas_cov_scale`` so that the
        mean x-y NEES on ``trajectories`` is 2: two fixed-point steps of ``s ← s · NEES(s) / 2`` (the
        NEES falls roughly in proportion to the scale), from the default ``window / step``."""
        super().tune_on(trajectories)
        if not self.calibrate_nees:
            return None
        steps = []
        for _ in range(2):
            scale = self.ekf.meas_cov_scale
            report = self._nees(trajectories)
            steps.append({"meas_cov_scale": scale, "mean_nees": report.mean})
            self._ekf_options["meas_cov_scale"] = scale * report.mean / 2.0
            self.__dict__.pop("ekf", None)  # rebuilt with the new scale on first use
        self.calibration = {"trajectories": [t.meta.name for t in trajectories], "steps": steps,
                            "meas_cov_scale": self._ekf_options["meas_cov_scale"]}
        log.info("%s: measurement covariance scale %.3g from the NEES on %s (%s)", self.name,
                 self.calibration["meas_cov_scale"], ", ".join(self.calibration["trajectories"]), steps)
        return self.calibration

    def _nees(self, trajectories: Sequence[Trajectory]) -> "NeesReport":
        per = {}
        for traj in trajectories:
            k0, states = self.states(traj)
            truth = np.asarray(traj.p_gt[k0:, :2], dtype=np.float64)
            per[traj.meta.name] = (states.t, position_nees(states.p[:, :2], states.cov_p[:, :2, :2], truth))
        return nees_report(per)

    @functools.cached_property
    def ekf(self) -> TlioFilter:
        """The filter: the ``ekf`` settings, ``meas_cov_scale`` by default ``window / step`` (module doc)."""
        options = dict(self._ekf_options)
        options.setdefault("meas_cov_scale", self.module.net.window / self.step)
        return TlioFilter(**options)

    @functools.cached_property
    def module(self) -> TlioModule:
        """The trained TLIO module, loaded on first use (CPU, eval mode)."""
        from idol_lightning.modules.position_base import load_position_module

        module = load_position_module(self.checkpoint)
        if not isinstance(module, TlioModule):
            raise ConfigError(f"TlioMethod: {self.checkpoint} holds a {type(module).__name__}, not a TlioModule "
                              f"(train one with +experiment=tlio_position)")
        return module

    @property
    def step(self) -> int:
        """Samples between window starts (the filter's update period)."""
        return self._step if self._step is not None else int(self.module.hparams.step)

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        reason = super().unavailable(traj)
        if reason is None and len(traj) < self.module.net.window:
            reason = f"{len(traj)} samples, fewer than the network's window of {self.module.net.window}"
        return reason

    def states(self, traj: Trajectory) -> tuple[int, TlioStates]:
        """The filter's estimate on ``traj`` from its start sample ``k0`` on (:func:`tlio_trajectory`)."""
        return tlio_trajectory(self.module, self.ekf, traj, self.orientation(traj), self.step)

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q = self.orientation(traj)
        q_source = np.where(np.isfinite(q).all(axis=1, keepdims=True), q, _IDENTITY)
        first, start = initial_position(traj)
        if not self.filter:
            x = torch.from_numpy(world_frame_inputs(traj, q))
            with torch.no_grad():
                pos = self.module.trajectory_positions(x, _dt(traj.t), torch.zeros(2)).double().numpy()
            return MethodOutput(pos=pos - pos[first] + start, q=q_source)
        k0, states = tlio_trajectory(self.module, self.ekf, traj, q, self.step)
        pos = np.empty((len(traj), 2))
        pos[:k0], pos[k0:] = states.p[0, :2], states.p[:, :2]
        q_out = q_source.copy()
        q_out[k0:] = states.q
        return MethodOutput(pos=pos, q=q_out)


@dataclass
class NeesReport:
    """x-y position NEES of TLIO's filter: per trajectory ``{name: (t (n,) s, nees (n,))}`` from the
    filter's start on (NaN where the ground truth is not finite), and over all their samples: the
    ``mean`` (2 for a consistent filter), the ``median`` (χ²₂: 1.39) and the fraction ``within_95``
    inside the two-sided 95 % χ²₂ interval ``[0.051, 7.38]`` (0.95 when consistent)."""

    trajectories: dict[str, tuple[np.ndarray, np.ndarray]]
    mean: float
    median: float
    within_95: float

    def __str__(self) -> str:
        return (f"x-y position NEES over {len(self.trajectories)} trajectories: mean {self.mean:.2f} (consistent: 2), "
                f"median {self.median:.2f} (1.39), within the 95 % χ²₂ interval {100 * self.within_95:.0f} % (95 %)")


def tlio_position_nees(checkpoint: str, trajectories: Sequence[Trajectory],
                       orientation: Optional[OrientationSource] = None, **options: Any) -> NeesReport:
    """The NEES of TLIO's x-y position on ``trajectories`` (the run's validation trajectories, say)
    with the TLIO ``checkpoint``, the orientation source and the :class:`TlioMethod` ``options``
    (``step``, ``ekf``). A source that needs preparing (tuned learned variants) is prepared on these
    trajectories, so pass held-out training trajectories, never test files."""
    method = TlioMethod(checkpoint, orientation, **options)
    if method.needs_tuning:
        method.tune_on(trajectories)
    return method._nees(trajectories)


def nees_report(per: dict[str, tuple[np.ndarray, np.ndarray]]) -> NeesReport:
    """:class:`NeesReport` of per-trajectory ``{name: (t, nees)}``."""
    values = np.concatenate([e for _, e in per.values()]) if per else np.zeros(0)
    values = values[np.isfinite(values)]
    if not len(values):
        raise ValueError("tlio_position_nees: no sample with a finite ground-truth position")
    low, high = chi2.ppf([0.025, 0.975], df=2)
    return NeesReport(per, float(values.mean()), float(np.median(values)),
                      float(np.mean((values >= low) & (values <= high))))
