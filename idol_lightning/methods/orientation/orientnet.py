"""OrientNet alone and OrientNet + EKF (the paper's filter, or the gyro-bias-state filter beyond it),
with the EKF's ``(q_scale, r_scale)`` optionally tuned on held-out training trajectories."""
from __future__ import annotations

import inspect
import logging
import math
from typing import Any, Iterator, Mapping, Optional, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.metrics.alignment import aligned_errors
from idol_lightning.filters import GyroBiasEKF
from idol_lightning.methods.base import MethodOutput
from idol_lightning.methods.orientation.base import ORIENTNET, OrientationMethod, orientnet_predictor, with_ground_truth

log = logging.getLogger(__name__)

# Grid cells per batched bias-state EKF call in a tuning search: on a 22 600-step trajectory one call
# of 64 copies took 6.7 s against 3.6 s for one (numpy's per-call overhead dominates).
GRID_BATCH = 64


class OrientNetMethod(OrientationMethod):
    """OrientNet alone, LSTM state carried through the trajectory: absolute orientation and Σ."""

    name = "orientnet"
    align = "none"
    needs_checkpoint = ORIENTNET

    def __init__(self, checkpoint: str, name: Optional[str] = None) -> None:
        if not checkpoint:
            raise ValueError(f"{type(self).__name__}: a checkpoint path is required")
        self.checkpoint = str(checkpoint)
        super().__init__(name)

    @property
    def predictor(self):
        """The loaded checkpoint (``OrientationPredictor``), shared by methods on the same file."""
        return orientnet_predictor(self.checkpoint)

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q, cov = self.measurements(traj)
        return MethodOutput(q=q, cov=cov)

    def measurements(self, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """OrientNet's ``q (N, 4)`` device → world and ``Σ (N, 3, 3)`` rad² for ``traj`` (what the EKFs are fed)."""
        return self.predictor.orientnet(traj)


class OrientNetEkfMethod(OrientNetMethod):
    """OrientNet fused with the gyro by the quaternion EKF (``Q = q_scale·I₃`` rad² per step, every
    ``R_k`` times ``r_scale``, the prior ``(first OrientNet output, init_sigma²·I₃)``).

    ``tune``: an optional grid ``{"q_scale": [...], "r_scale": [...]}``; then :meth:`tune_on` must
    pick the pair with the lowest orientation RMSE on held-out *training* trajectories (the fit
    split's validation part) before the method runs: the paper set its ``Q`` "based on
    experimentation with our training data", and this makes that experiment a reproducible step.
    ``gyro_bias`` (beyond the paper): fuse with :class:`~idol_lightning.filters.gyro_bias_ekf.GyroBiasEKF`,
    the same EKF with the gyro bias as three more states; a mapping of its ``bias_walk``,
    ``bias_sigma`` and ``gate`` (its soft χ² outlier gate; ``{}`` for their defaults) and, for its
    accelerometer tilt update, ``accel_sigma`` and ``accel_gate``, or None for the paper's filter.
    ``calibrate_sigma`` (with ``tune``): :meth:`tune_on` also fits one factor ``c²`` on the state
    covariance, the mean of ``e² / tr P`` over the steps of the same trajectories (the maximum
    likelihood scale when ``|δ|² / tr(c² P)`` should average 1, as for a Gaussian error; per-step
    ratios, so the prior's large ``P`` at the first steps does not dilute it), and the method
    outputs ``c² P``; orientations are unchanged.
    """

    name = "orientnet_ekf"

    def __init__(self, checkpoint: str, q_scale: float = 0.005, r_scale: float = 1.0,
                 tune: Optional[Mapping[str, Sequence[float]]] = None, calibrate_sigma: bool = False,
                 init_sigma: float = 1.0, gyro_bias: Optional[Mapping[str, float]] = None,
                 name: Optional[str] = None) -> None:
        if not q_scale >= 0:
            raise ValueError(f"OrientNetEkfMethod: q_scale must be >= 0, got {q_scale}")
        if not r_scale > 0:
            raise ValueError(f"OrientNetEkfMethod: r_scale must be > 0, got {r_scale}")
        if not init_sigma > 0:
            raise ValueError(f"OrientNetEkfMethod: init_sigma must be > 0, got {init_sigma}")
        self.q_scale, self.r_scale, self.init_sigma = float(q_scale), float(r_scale), float(init_sigma)
        self.gyro_bias = checked_filter(gyro_bias, "OrientNetEkfMethod: gyro_bias")
        self.grid: Optional[dict[str, list[float]]] = None
        if tune is not None:
            unknown = sorted(set(tune) - {"q_scale", "r_scale"})
            if unknown:
                raise ValueError(f"OrientNetEkfMethod: tune has unknown keys {unknown} (use q_scale, r_scale)")
            self.grid = {"q_scale": [float(v) for v in tune.get("q_scale", [q_scale])],
                         "r_scale": [float(v) for v in tune.get("r_scale", [r_scale])]}
            if not all(self.grid.values()) or min(self.grid["q_scale"]) < 0 or min(self.grid["r_scale"]) <= 0:
                raise ValueError(f"OrientNetEkfMethod: tune needs non-empty lists, q_scale >= 0 and r_scale > 0, "
                                 f"got {dict(tune)}")
        if calibrate_sigma and tune is None:
            raise ValueError("OrientNetEkfMethod: calibrate_sigma needs tune (it is fitted by tune_on)")
        self.calibrate_sigma = bool(calibrate_sigma)
        self.cov_scale = 1.0  # c² on the state covariance (calibrate_sigma)
        self.tuning: Optional[dict[str, Any]] = None  # what tune_on chose, and on what
        super().__init__(checkpoint, name)

    @property
    def needs_tuning(self) -> bool:
        return self.grid is not None and self.tuning is None

    def tune_on(self, trajectories: Sequence[Trajectory]) -> Optional[dict[str, Any]]:
        """Choose ``(q_scale, r_scale)`` from the grid on ``trajectories`` (never the test set).

        Returns ``{"q_scale", "r_scale", "cov_scale", "rmse", "trajectories": [names], "grid": {"q,r":
        rmse}}``; None when the method has no grid. Raises ``ValueError`` without trajectories with
        ground truth.
        """
        if self.grid is None:
            return None
        usable, nets = self._tuning_set(trajectories)
        grid = self._grid_rmse(usable, nets, self.gyro_bias)
        q_scale, r_scale = min(grid, key=grid.get)
        self._adopt(usable, nets, self.gyro_bias, q_scale, r_scale)
        self.tuning = {"q_scale": q_scale, "r_scale": r_scale, "cov_scale": self.cov_scale,
                       "rmse": grid[q_scale, r_scale], "trajectories": [t.meta.name for t in usable],
                       "grid": grid_keys(grid)}
        log.info("method %s: EKF tuned on %d trajectories: q_scale %g, r_scale %g (RMSE %.4f rad)", self.name,
                 len(usable), q_scale, r_scale, grid[q_scale, r_scale])
        return self.tuning

    def estimate(self, traj: Trajectory) -> MethodOutput:
        if self.needs_tuning:
            raise ValueError(f"method '{self.name}' has a tuning grid but was not tuned (call tune_on with the "
                             f"fit split's validation trajectories first)")
        ((q, P),) = self._fuse(traj, *self.measurements(traj), self.gyro_bias, [(self.q_scale, self.r_scale)])
        return MethodOutput(q=q, cov=self.cov_scale * P)

    # -------------------------------------------------------------- the search, shared by subclasses

    def _tuning_set(self, trajectories: Sequence[Trajectory]) -> tuple[list[Trajectory], list[tuple]]:
        """The trajectories with ground truth and the EKF's measurements on each (:meth:`measurements`),
        computed once for every grid cell."""
        usable = with_ground_truth(trajectories)
        if not usable:
            raise ValueError(f"method '{self.name}': no trajectory with ground truth to tune the EKF on")
        return usable, [self.measurements(t) for t in usable]

    def rmse_with(self, trajectories: Sequence[Trajectory], measurements: Sequence[tuple],
                  cells: Optional[Sequence[tuple[float, float]]] = None) -> dict[tuple[float, float], float]:
        """``{(q_scale, r_scale): RMSE}`` (rad, over every scored step of ``trajectories``) of this
        method's filter (its ``gyro_bias`` variant and ``init_sigma``) fed ``measurements`` in place of
        OrientNet's outputs: one ``(q (N, 4) device → world, Σ (N, 3, 3) rad² in q's tangent space)``
        per trajectory. ``cells``: the settings to run (default: the method's own ``(q_scale, r_scale)``;
        :meth:`tuning_cells` for its grid)."""
        cells = [(self.q_scale, self.r_scale)] if cells is None else cells
        return self._grid_rmse(trajectories, measurements, self.gyro_bias, cells)

    def tuning_cells(self) -> list[tuple[float, float]]:
        """Every ``(q_scale, r_scale)`` of the tuning grid, in its order (empty without one)."""
        if self.grid is None:
            return []
        return [(q, r) for q in self.grid["q_scale"] for r in self.grid["r_scale"]]

    def _grid_rmse(self, usable: Sequence[Trajectory], nets: Sequence[tuple], gyro_bias: Optional[Mapping[str, Any]],
                   cells: Optional[Sequence[tuple[float, float]]] = None) -> dict[tuple[float, float], float]:
        """``{(q_scale, r_scale): RMSE}`` (rad, over every scored step of ``usable``) of the filter
        ``gyro_bias`` (None: the paper's) on ``nets`` at every cell of ``cells`` (default: the grid), in order."""
        cells = self.tuning_cells() if cells is None else list(cells)
        sum_sq, count = np.zeros(len(cells)), np.zeros(len(cells))
        for traj, (q_net, cov_net) in zip(usable, nets):
            for i, (q, _) in enumerate(self._fuse(traj, q_net, cov_net, gyro_bias, cells)):
                errors = aligned_errors(traj, q)
                sum_sq[i] += float(np.nansum(errors**2))
                count[i] += int(np.isfinite(errors).sum())
        return {cell: math.sqrt(v / n) for cell, v, n in zip(cells, sum_sq, count)}

    def _adopt(self, usable: Sequence[Trajectory], nets: Sequence[tuple], gyro_bias: Optional[Mapping[str, Any]],
               q_scale: float, r_scale: float) -> None:
        """Take the chosen filter and cell; with ``calibrate_sigma``, fit ``c²`` on the same trajectories."""
        self.gyro_bias = None if gyro_bias is None else dict(gyro_bias)
        self.q_scale, self.r_scale = q_scale, r_scale
        if not self.calibrate_sigma:
            return
        ratios = []
        for traj, (q_net, cov_net) in zip(usable, nets):
            ((q, P),) = self._fuse(traj, q_net, cov_net, gyro_bias, [(q_scale, r_scale)])
            errors = aligned_errors(traj, q)
            scored = np.isfinite(errors)
            ratios.append(errors[scored] ** 2 / np.trace(P[scored], axis1=1, axis2=2))
        self.cov_scale = float(np.mean(np.concatenate(ratios)))

    def _fuse(self, traj: Trajectory, q_net: np.ndarray, cov_net: np.ndarray, gyro_bias: Optional[Mapping[str, Any]],
              cells: Sequence[tuple[float, float]]) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """The filter ``gyro_bias`` (None: the paper's EKF) on OrientNet's outputs for ``traj`` at each
        ``(q_scale, r_scale)`` of ``cells``: ``q (N, 4)``, ``P (N, 3, 3)`` per cell, in order. The
        bias-state filter runs the cells as one batch (:data:`GRID_BATCH` at a time)."""
        if gyro_bias is None:
            for q_scale, r_scale in cells:
                yield self.predictor.fuse(traj, q_net, cov_net, q_scale, r_scale, self.init_sigma)
            return
        dt = np.diff(traj.t, prepend=traj.t[0])
        for start in range(0, len(cells), GRID_BATCH):
            q_scale, r_scale = np.array(cells[start:start + GRID_BATCH]).T
            ekf = GyroBiasEKF(q_scale=q_scale, r_scale=r_scale, init_sigma=self.init_sigma, **gyro_bias)
            batch = len(q_scale)
            copies = [np.broadcast_to(a[None], (batch, *a.shape)) for a in (traj.gyr, dt, q_net, cov_net, traj.acc)]
            q, P, _ = ekf(*copies[:4], acc=None if gyro_bias.get("accel_sigma") is None else copies[4])
            yield from zip(q, P)


FILTER_KEYS = ("bias_walk", "bias_sigma", "gate", "accel_sigma", "accel_gate")


def checked_filter(gyro_bias: Optional[Mapping[str, Any]], where: str) -> Optional[dict[str, Any]]:
    """An EKF variant (None: the paper's filter; else GyroBiasEKF's ``bias_walk``, ``bias_sigma``,
    ``gate``, ``accel_sigma``, ``accel_gate``) as a dict, its keys and values checked now rather than
    on the first trajectory."""
    if gyro_bias is None:
        return None
    if not isinstance(gyro_bias, Mapping):
        raise ValueError(f"{where}: expected null or a mapping of {', '.join(FILTER_KEYS)}; got {gyro_bias!r}")
    unknown = sorted(set(gyro_bias) - set(FILTER_KEYS))
    if unknown:
        raise ValueError(f"{where} has unknown keys {unknown} (use {', '.join(FILTER_KEYS)})")
    try:
        GyroBiasEKF(**gyro_bias)  # bad values fail here
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from err
    return dict(gyro_bias)


def grid_keys(grid: Mapping[tuple[float, float], float]) -> dict[str, float]:
    """A grid's cells as ``"q_scale,r_scale"`` keys (for JSON)."""
    return {f"{q:g},{r:g}": v for (q, r), v in grid.items()}


def describe_filter(gyro_bias: Optional[Mapping[str, Any]]) -> str:
    """What an EKF variant (``gyro_bias`` of :class:`OrientNetEkfMethod`) is, in words."""
    if gyro_bias is None:
        return "the paper's EKF"
    settings = {**{k: v.default for k, v in inspect.signature(GyroBiasEKF).parameters.items()}, **gyro_bias}
    state = "no bias state" if settings["bias_sigma"] == 0 and settings["bias_walk"] == 0 else "bias state"
    gate = "no gate" if settings["gate"] is None else f"χ² gate {settings['gate']:g}"
    if settings["accel_sigma"] is None:
        return f"{state}, {gate}"
    return (f"{state}, {gate}, accelerometer tilt σ {settings['accel_sigma']:g} m/s² "
            f"within {settings['accel_gate']:g} m/s² of g")
