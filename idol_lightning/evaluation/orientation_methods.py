"""Every orientation method of Table 1 behind one interface (docs/methods.md, docs/metrics.md).

A method is a callable object ``method(traj) -> MethodOutput`` with a ``name`` and an ``align``
mode that the benchmark passes to the scorer:

- ``"heading"``: the estimate lives in the method's own z-up world frame (the phone's CoreMotion
  frame, a filter's magnetic-north ENU frame), which differs from the ground truth's by a heading
  only; it is rotated about the vertical by one heading offset per trajectory, the circular mean
  over its steps (BROAD's convention): API, Madgwick, Mahony, VQF, MUSE. Aligning once by the
  initial orientation instead (``align: start``, docs/metrics.md): a single-step alignment turns the filter's
  start-up transient (its first heading from one, possibly distorted, magnetometer sample; its
  first tilt from one accelerometer sample in motion) into a constant error for the whole
  trajectory, which penalised the baselines by up to 1.2 rad on ``mini``. The fitted heading only
  favours them; ``align: start`` in ``conf/methods/orientation.yaml`` restores the old rule.
- ``"none"``: the estimate is already in the ground truth's frame. Relative methods (gyro
  integration, Brossard et al.) start from the true initial orientation; OrientNet and
  OrientNet + EKF are absolute (trained to output the world frame) and must not be aligned.

Magnetometer for the classical filters (``calibration`` of :class:`ClassicalMethod`): the filters
assume a calibrated field, as a phone's OS would deliver it. Fairness rule: no baseline gets a
worse calibration than OrientNet's (an ellipsoid fitted on the building's training data, stored in
the checkpoint). The default ``"auto"`` takes, in order: an ellipsoid fitted on the trajectory's own
calibration segment (``meta.calibration``; it sees this recording's hard iron, so it is at least as
good as the model's); else the OrientNet checkpoint's calibration, when one is given (the model's
own input); else a fit on the whole trajectory (which needs rotations about all axes: walking
alone, mostly about the vertical, does not determine the ellipsoid, and then it fails with a clear
error). ``"checkpoint"`` always uses the checkpoint's calibration; ``"none"`` passes the readings as
they are (for data whose magnetometer is already calibrated).

Methods are built from the Hydra node ``conf/methods/orientation.yaml`` by
:func:`instantiate_methods`, which fills in checkpoints and skips learned methods that have none.
"""
from __future__ import annotations

import functools
import inspect
import logging
import math
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Optional, Sequence, Union

import hydra
import numpy as np
import vqf

from idol_lightning.baselines.orientation import MuseParams, gyro_integration, madgwick, mahony, muse, vqf_filter
from idol_lightning.baselines.orientation.brossard import brossard
from idol_lightning.calibration.magnetometer import MagCalibration, calibration_samples, fit_ellipsoid
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.evaluation.runs import OPT_IN
from idol_lightning.evaluation.scorer import aligned_errors
from idol_lightning.filters import GyroBiasEKF
from idol_lightning.methods.base import Method, MethodOutput
from idol_lightning.metrics import align_orientation
from idol_lightning.modules.gyro_denoising_module import GyroDenoisingModule

log = logging.getLogger(__name__)

ORIENTNET = "orientnet"  # checkpoint kind of OrientNet (and of its magnetometer calibration)
BROSSARD = "brossard"  # checkpoint kind of the Brossard et al. gyro-denoising network
POSITION = "position"  # checkpoint kind of a position network (IDOL's PositionModule)
CALIBRATION_POLICIES = ("auto", "checkpoint", "none")
RUNS_SEPARATOR = "@"  # checkpoint key of a method's own runs: <kind>@<runs> (instantiate_methods)
# A methods-config key: ``ensemble_runs: [NAME, ...]`` gives an ensemble row (EnsembleMeasurements) the OrientNet
# runs of its column under the folders NAME beside the table's OrientNet runs as its further members.
ENSEMBLE_RUNS = "ensemble_runs"
# Grid cells per batched bias-state EKF call in a tuning search: on a 22 600-step trajectory one call
# of 64 copies took 6.7 s against 3.6 s for one (numpy's per-call overhead dominates).
GRID_BATCH = 64


class OrientationMethod(Method):
    """An orientation method (:class:`~idol_lightning.methods.base.Method` whose output has ``q``)."""

    name: str = "method"
    align: str = "heading"  # one of the scorer's ALIGN_MODES (module doc)

    def __call__(self, traj: Trajectory) -> MethodOutput:
        out = super().__call__(traj)
        if out.q is None:
            raise ValueError(f"{traj.meta.source}: orientation method '{self.name}' returned no orientation")
        return out


def _dt(traj: Trajectory) -> np.ndarray:
    """``dt[k] = t_k − t_{k−1}`` (s), ``dt[0] = 0``."""
    return np.diff(traj.t, prepend=traj.t[0])


def _first_finite(q: np.ndarray) -> int:
    return int(np.argmax(np.isfinite(q).all(axis=1)))


def _from_true_start(traj: Trajectory, q_rel: np.ndarray) -> np.ndarray:
    """Relative orientations ``q_rel`` re-expressed so they equal the ground truth at its first finite step."""
    return align_orientation(q_rel, traj.q_gt, at=_first_finite(traj.q_gt))


def with_ground_truth(trajectories: Sequence[Trajectory]) -> list[Trajectory]:
    """The trajectories with a finite ground-truth orientation somewhere (the ones a tuning or a score can use)."""
    return [t for t in trajectories if _need_ground_truth(t) is None]


def _need_ground_truth(traj: Trajectory) -> Optional[str]:
    if traj.q_gt is None or not np.isfinite(traj.q_gt).all(axis=1).any():
        return "no finite ground-truth orientation to start from"
    return None


@functools.lru_cache(maxsize=4)
def orientnet_predictor(checkpoint: str):
    """The ``OrientationPredictor`` of an OrientNet checkpoint, loaded once and shared."""
    from idol_lightning.inference import OrientationPredictor

    return OrientationPredictor.from_checkpoint(checkpoint)


# ----------------------------------------------------------------------------------- methods


class ApiMethod(OrientationMethod):
    """The phone's own estimate (CoreMotion), ``traj.q_api``, in its own reference frame."""

    name = "api"
    align = "heading"

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        return None if traj.q_api is not None else "the trajectory has no API orientation (q_api)"

    def estimate(self, traj: Trajectory) -> MethodOutput:
        return MethodOutput(q=traj.q_api)


class GyroMethod(OrientationMethod):
    """Raw gyro integration from the true initial orientation (dead reckoning)."""

    name = "gyro"
    align = "none"

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        return _need_ground_truth(traj)

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q_rel = gyro_integration(traj.gyr, np.array([1.0, 0.0, 0.0, 0.0]), _dt(traj))
        return MethodOutput(q=_from_true_start(traj, q_rel))


def _muse(acc, gyr, mag, rate_hz, **params):
    return muse(acc, gyr, mag, rate_hz, MuseParams(**params))


FILTERS: dict[str, Callable[..., np.ndarray]] = {"madgwick": madgwick, "mahony": mahony, "vqf": vqf_filter,
                                                 "muse": _muse}


def _filter_parameters(name: str) -> set[str]:
    """Parameter names each filter accepts (so typos fail at construction)."""
    if name == "vqf":
        return {"offline", *vqf.VQF(0.01).params}
    if name == "muse":
        return set(inspect.signature(MuseParams).parameters)
    return {p.name for p in inspect.signature(FILTERS[name]).parameters.values() if p.kind is p.KEYWORD_ONLY}


class ClassicalMethod(OrientationMethod):
    """A classical 9-axis filter (Madgwick, Mahony, VQF, MUSE) on the calibrated magnetometer.

    ``filter``: one of :data:`FILTERS`; ``params``: the filter's parameters (authors' defaults when
    left out; see ``conf/methods/orientation.yaml``); ``calibration``: one of
    :data:`CALIBRATION_POLICIES` (module doc); ``checkpoint``: the OrientNet checkpoint whose
    calibration ``"checkpoint"`` uses and ``"auto"`` falls back to. The filter runs at the
    trajectory's median rate on the field in µT.
    """

    align = "heading"
    uses_checkpoint = ORIENTNET

    def __init__(self, filter: str, params: Optional[Mapping[str, Any]] = None, calibration: str = "auto",
                 checkpoint: Optional[str] = None, name: Optional[str] = None, align: Optional[str] = None) -> None:
        if filter not in FILTERS:
            raise ValueError(f"ClassicalMethod: unknown filter {filter!r}; choose one of {sorted(FILTERS)}")
        if calibration not in CALIBRATION_POLICIES:
            raise ValueError(f"ClassicalMethod({filter}): calibration must be one of {CALIBRATION_POLICIES}, "
                             f"got {calibration!r}")
        if calibration == "checkpoint" and checkpoint is None:
            raise ValueError(f"ClassicalMethod({filter}): calibration='checkpoint' needs an OrientNet checkpoint")
        self.params = dict(params or {})
        unknown = sorted(set(self.params) - _filter_parameters(filter))
        if unknown:
            raise ValueError(f"ClassicalMethod({filter}): unknown parameters {unknown}; "
                             f"accepted: {sorted(_filter_parameters(filter))}")
        if filter == "muse":
            MuseParams(**self.params)  # validates the values now rather than on the first trajectory
        self.filter, self.calibration = filter, calibration
        self.checkpoint = None if checkpoint is None else str(checkpoint)
        super().__init__(name if name is not None else filter, align)

    def calibration_for(self, traj: Trajectory) -> Optional[MagCalibration]:
        """The calibration the policy picks for ``traj`` (None for ``"none"``)."""
        if self.calibration == "none":
            return None
        if self.calibration == "auto":
            own = segment_calibration(traj)
            if own is not None:
                return own
            if self.checkpoint is None:
                return whole_trajectory_calibration(traj)
        return orientnet_predictor(self.checkpoint).calibration_for(traj)

    def magnetometer(self, traj: Trajectory) -> np.ndarray:
        """The field the filter gets, ``(N, 3)`` µT."""
        cal = self.calibration_for(traj)
        return traj.mag if cal is None else cal.field_strength_uT * np.asarray(cal.apply(traj.mag))

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q = FILTERS[self.filter](traj.acc, traj.gyr, self.magnetometer(traj), traj.rate, **self.params)
        return MethodOutput(q=q)


def segment_calibration(traj: Trajectory) -> Optional[MagCalibration]:
    """Ellipsoid fit on ``traj``'s calibration segment; None without one or when it does not determine the fit."""
    if traj.meta.calibration is None:
        return None
    try:
        return fit_ellipsoid(calibration_samples([traj], "calibration"))
    except ValueError as err:
        log.warning("%s: calibration segment %s unusable (%s)", traj.meta.source, traj.meta.calibration, err)
        return None


def whole_trajectory_calibration(traj: Trajectory) -> MagCalibration:
    """Ellipsoid fit on every sample of ``traj``; raises a clear error when the motion does not determine it."""
    try:
        return fit_ellipsoid(calibration_samples([traj], "all"))
    except ValueError as err:
        raise ValueError(f"{traj.meta.source}: cannot calibrate the magnetometer on this trajectory, which has no "
                         f"usable calibration segment ({err}); give the OrientNet checkpoint (its calibration "
                         f"is used then) or calibration='none'") from err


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
    ``bias_sigma`` and ``gate`` (its soft χ² outlier gate; ``{}`` for their defaults), or None for
    the paper's filter.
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
                       "grid": _grid_keys(grid)}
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
            q, P, _ = ekf(*(np.broadcast_to(a[None], (batch, *a.shape)) for a in (traj.gyr, dt, q_net, cov_net)))
            yield from zip(q, P)


def checked_filter(gyro_bias: Optional[Mapping[str, Any]], where: str) -> Optional[dict[str, Any]]:
    """An EKF variant (None: the paper's filter; else GyroBiasEKF's ``bias_walk``, ``bias_sigma``,
    ``gate``) as a dict, its keys and values checked now rather than on the first trajectory."""
    if gyro_bias is None:
        return None
    if not isinstance(gyro_bias, Mapping):
        raise ValueError(f"{where}: expected null or a mapping of bias_walk, bias_sigma, gate; got {gyro_bias!r}")
    unknown = sorted(set(gyro_bias) - {"bias_walk", "bias_sigma", "gate"})
    if unknown:
        raise ValueError(f"{where} has unknown keys {unknown} (use bias_walk, bias_sigma, gate)")
    try:
        GyroBiasEKF(**gyro_bias)  # bad values fail here
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from err
    return dict(gyro_bias)


def _grid_keys(grid: Mapping[tuple[float, float], float]) -> dict[str, float]:
    """A grid's cells as ``"q_scale,r_scale"`` keys (for JSON)."""
    return {f"{q:g},{r:g}": v for (q, r), v in grid.items()}


def describe_filter(gyro_bias: Optional[Mapping[str, Any]]) -> str:
    """What an EKF variant (``gyro_bias`` of :class:`OrientNetEkfMethod`) is, in words."""
    if gyro_bias is None:
        return "the paper's EKF"
    settings = {**{k: v.default for k, v in inspect.signature(GyroBiasEKF).parameters.items()}, **gyro_bias}
    state = "no bias state" if settings["bias_sigma"] == 0 and settings["bias_walk"] == 0 else "bias state"
    gate = "no gate" if settings["gate"] is None else f"χ² gate {settings['gate']:g}"
    return f"{state}, {gate}"


class OrientNetEkfChoiceMethod(OrientNetEkfMethod):
    """OrientNet + EKF with the filter itself chosen on validation data (docs/methods.md, "How the EKF is chosen").

    ``variants``: ``{name: gyro_bias}``, each an EKF of :class:`OrientNetEkfMethod` (None: the paper's
    filter; a mapping: :class:`~idol_lightning.filters.gyro_bias_ekf.GyroBiasEKF`'s ``bias_walk``,
    ``bias_sigma``, ``gate``, with ``bias_sigma = bias_walk = 0`` for no bias state). :meth:`tune_on`
    runs every variant at every cell of ``tune`` on the held-out training trajectories (OrientNet
    run once per trajectory), takes the variant and cell with the lowest RMSE (the first listed on a
    tie), then calibrates σ (``calibrate_sigma``) on the same trajectories. The method refuses to
    estimate before that.
    """

    name = "orientnet_ekf_chosen"

    def __init__(self, checkpoint: str, variants: Mapping[str, Optional[Mapping[str, Any]]],
                 tune: Mapping[str, Sequence[float]], calibrate_sigma: bool = True, init_sigma: float = 1.0,
                 name: Optional[str] = None) -> None:
        if not variants:
            raise ValueError("OrientNetEkfChoiceMethod: variants is empty; give {name: null | {bias_walk, "
                             "bias_sigma, gate}}")
        if tune is None:
            raise ValueError("OrientNetEkfChoiceMethod: tune is required ({q_scale: [...], r_scale: [...]})")
        self.variants = {str(key): checked_filter(gyro_bias, f"OrientNetEkfChoiceMethod: variants.{key}")
                         for key, gyro_bias in variants.items()}
        super().__init__(checkpoint, tune=tune, calibrate_sigma=calibrate_sigma, init_sigma=init_sigma, name=name)

    def tune_on(self, trajectories: Sequence[Trajectory]) -> dict[str, Any]:
        """Choose the variant and ``(q_scale, r_scale)`` on ``trajectories`` (never the test set).

        Returns the base record (``q_scale``, ``r_scale``, ``cov_scale``, ``rmse``, ``trajectories``)
        with ``variant`` (the chosen name), ``gyro_bias`` (its settings), ``variants``: ``{name:
        {"filter": words, "gyro_bias", "q_scale", "r_scale", "rmse"}}`` (each variant at its best cell)
        and ``grid``: ``{name: {"q,r": rmse}}`` (every cell searched).
        """
        usable, nets = self._tuning_set(trajectories)
        grids = {name: self._grid_rmse(usable, nets, gyro_bias) for name, gyro_bias in self.variants.items()}
        best = {name: min(grid, key=grid.get) for name, grid in grids.items()}
        chosen = min(grids, key=lambda name: grids[name][best[name]])
        self._adopt(usable, nets, self.variants[chosen], *best[chosen])
        self.tuning = {"variant": chosen, "gyro_bias": self.gyro_bias, "q_scale": self.q_scale,
                       "r_scale": self.r_scale, "cov_scale": self.cov_scale, "rmse": grids[chosen][best[chosen]],
                       "trajectories": [t.meta.name for t in usable],
                       "variants": {name: {"filter": describe_filter(gb), "gyro_bias": gb, "q_scale": best[name][0],
                                           "r_scale": best[name][1], "rmse": grids[name][best[name]]}
                                    for name, gb in self.variants.items()},
                       "grid": {name: _grid_keys(grid) for name, grid in grids.items()}}
        log.info("method %s: chose %s (%s), q_scale %g, r_scale %g on %d trajectories (RMSE %.4f rad)", self.name,
                 chosen, describe_filter(self.gyro_bias), self.q_scale, self.r_scale, len(usable),
                 self.tuning["rmse"])
        return self.tuning


class OrientNetEkfSigmaModelMethod(OrientNetEkfChoiceMethod):
    """:class:`OrientNetEkfChoiceMethod` fed a re-predicted covariance in place of OrientNet's own (beyond
    the paper; :mod:`~idol_lightning.calibration.orientnet_sigma`): :meth:`tune_on` first fits the
    :class:`~idol_lightning.calibration.orientnet_sigma.SigmaModel` on the held-out training
    trajectories (OrientNet's ``q̂`` against the truth), then chooses the variant and cell on the
    same trajectories with the model's ``Σ``. ``q̂`` is OrientNet's, unchanged."""

    name = "orientnet_ekf_sigma_model"

    def __init__(self, *args: Any, ridge: float = 1e-3, **kwargs: Any) -> None:
        if not ridge >= 0:
            raise ValueError(f"OrientNetEkfSigmaModelMethod: ridge must be >= 0, got {ridge}")
        self.ridge = float(ridge)
        self.sigma_model = None  # the fitted SigmaModel (tune_on)
        super().__init__(*args, **kwargs)

    def measurements(self, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """OrientNet's ``q̂`` with the fitted model's ``Σ`` (rad²); refuses before :meth:`tune_on`."""
        if self.sigma_model is None:
            raise ValueError(f"method '{self.name}' fits its covariance model in tune_on (call it with the fit "
                             f"split's validation trajectories first)")
        q, cov = self.predictor.orientnet(traj)
        return q, self.sigma_model.covariance(traj, q, cov, self.predictor.calibration_for(traj))

    def tune_on(self, trajectories: Sequence[Trajectory]) -> dict[str, Any]:
        """Fit the covariance model on ``trajectories`` (never the test set), then choose the EKF as the
        parent does; the record adds ``sigma_model`` (:meth:`SigmaModel.describe`)."""
        from idol_lightning.calibration.orientnet_sigma import SigmaModel

        usable = with_ground_truth(trajectories)
        samples = [(t, *self.predictor.orientnet(t), self.predictor.calibration_for(t)) for t in usable]
        self.sigma_model = SigmaModel.fit(samples, ridge=self.ridge)
        record = super().tune_on(usable)
        record["sigma_model"] = self.sigma_model.describe()
        return record


def ensemble_moments(q: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One orientation and covariance per step from ``K`` OrientNet outputs: ``q (K, N, 4)`` device →
    world, ``Σ (K, N, 3, 3)`` rad² in each member's local tangent space (``q_true = q_k ⊞ δ``).

    Returns the chordal L2 mean ``q̄ (N, 4)`` (scipy's ``Rotation.mean``) and the moment-matched covariance
    of the members' mixture in ``q̄``'s tangent space, ``Σ̄ = (1/K) Σ_k (A_k Σ_k A_kᵀ + d_k d_kᵀ)`` with
    ``d_k = q_k ⊟ q̄`` and ``A_k`` the rotation matrix of ``q̄⁻¹ ⊗ q_k`` (which carries member ``k``'s
    tangent space into ``q̄``'s): the members' own uncertainty plus their disagreement.
    """
    from scipy.spatial.transform import Rotation

    from idol_lightning.geometry import boxminus, quat_conj, quat_mul, to_rotmat

    q, cov = np.asarray(q, dtype=np.float64), np.asarray(cov, dtype=np.float64)
    if q.ndim != 3 or q.shape[-1] != 4 or cov.shape != (*q.shape[:2], 3, 3):
        raise ValueError(f"ensemble_moments: expected q (K, N, 4) and Σ (K, N, 3, 3), got {q.shape} and {cov.shape}")
    members = Rotation.from_quat(np.moveaxis(q, 0, 1), scalar_first=True)  # (N, K)
    mean = members.mean(axis=1).as_quat(scalar_first=True)  # (N, 4)
    d = boxminus(q, np.broadcast_to(mean, q.shape))  # (K, N, 3)
    A = to_rotmat(quat_mul(quat_conj(np.broadcast_to(mean, q.shape)), q))  # (K, N, 3, 3)
    spread = d[..., :, None] * d[..., None, :]
    return mean, np.mean(A @ cov @ np.swapaxes(A, -1, -2) + spread, axis=0)


class EnsembleMeasurements:
    """Mixin for the OrientNet methods (beyond the paper): the measurement is a deep ensemble's,
    :func:`ensemble_moments` of OrientNet run from ``checkpoint`` and every checkpoint of ``members``
    (networks trained the same way from other seeds): the mean orientation, and Σ = the networks' own
    plus their disagreement, which is large where the networks learned the field differently."""

    def __init__(self, checkpoint: str, *args: Any, members: Sequence[str] = (), **kwargs: Any) -> None:
        self.members = [str(m) for m in members]
        if not self.members:
            raise ValueError(f"{type(self).__name__}: members is empty; give the checkpoints of the other networks "
                             f"(ensemble_runs in the methods config)")
        super().__init__(checkpoint, *args, **kwargs)

    @property
    def predictors(self) -> list:
        """The loaded checkpoints (``OrientationPredictor``): ``checkpoint`` first, then ``members``."""
        return [orientnet_predictor(c) for c in (self.checkpoint, *self.members)]

    def measurements(self, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """The ensemble's ``q̄ (N, 4)`` device → world and ``Σ̄ (N, 3, 3)`` rad² for ``traj``."""
        outputs = [p.orientnet(traj) for p in self.predictors]
        return ensemble_moments(np.stack([q for q, _ in outputs]), np.stack([c for _, c in outputs]))


class OrientNetEnsembleMethod(EnsembleMeasurements, OrientNetMethod):
    """OrientNet as a deep ensemble (:class:`EnsembleMeasurements`): the mean of the networks and its Σ̄."""

    name = "orientnet_ensemble"


class OrientNetEkfEnsembleMethod(EnsembleMeasurements, OrientNetEkfChoiceMethod):
    """:class:`OrientNetEkfChoiceMethod` fed the ensemble's mean and Σ̄ (:class:`EnsembleMeasurements`)
    in place of one network's outputs: the same variants and grid, chosen on the same validation
    trajectories."""

    name = "orientnet_ekf_chosen_ensemble"


class BrossardMethod(OrientationMethod):
    """Brossard et al. 2020: the learned gyro denoiser (``GyroDenoisingModule`` checkpoint), integrated
    open loop (:func:`~idol_lightning.baselines.orientation.brossard.brossard`) from the true initial
    orientation (at the ground truth's first finite step)."""

    name = "brossard"
    align = "none"
    needs_checkpoint = BROSSARD

    def __init__(self, checkpoint: str, name: Optional[str] = None) -> None:
        if not checkpoint:
            raise ValueError("BrossardMethod: a checkpoint path is required")
        self.checkpoint = str(checkpoint)
        super().__init__(name)

    @functools.cached_property
    def module(self) -> GyroDenoisingModule:
        """The trained denoiser, loaded on first use (CPU)."""
        return GyroDenoisingModule.load_from_checkpoint(self.checkpoint, map_location="cpu").eval()

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        return _need_ground_truth(traj)

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q_rel = brossard(self.module, traj.acc, traj.gyr, traj.rate, np.array([1.0, 0.0, 0.0, 0.0]))
        return MethodOutput(q=_from_true_start(traj, q_rel))


# ------------------------------------------------------------------------------ from config

Checkpoints = Union[None, str, Path, Mapping[str, Union[str, Path]]]


def checkpoint_map(checkpoints: Checkpoints) -> dict[str, str]:
    """``{kind: path}``; a bare path is the OrientNet checkpoint. A key ``<kind>@<runs>`` is the
    checkpoint for the methods whose config says ``runs: <runs>`` (:func:`instantiate_methods`)."""
    if checkpoints is None:
        return {}
    if isinstance(checkpoints, (str, Path)):
        return {ORIENTNET: str(checkpoints)}
    unknown = sorted(k for k in checkpoints if k.split(RUNS_SEPARATOR)[0] not in (ORIENTNET, BROSSARD, POSITION))
    if unknown:
        raise ValueError(f"unknown checkpoint kinds {unknown}; use {ORIENTNET!r}, {BROSSARD!r} and {POSITION!r} "
                         f"(or KIND{RUNS_SEPARATOR}RUNS for a method's own runs)")
    return {k: str(v) for k, v in checkpoints.items() if v is not None}


def instantiate_methods(cfg: Mapping[str, Any], checkpoints: Checkpoints = None) -> list[Method]:
    """Methods from a ``methods`` config node ``{name: {_target_: ..., ...}}``, named by their keys.

    A missing or ``checkpoint: null`` entry is filled from ``checkpoints`` (a path: the OrientNet
    checkpoint; or ``{"orientnet": path, "brossard": path}``) for methods that use one. A method
    that needs one (learned methods, classical filters with ``calibration: checkpoint``) is skipped
    with a logged note when none is available; the classical filters' ``"auto"`` calibration falls
    back to the OrientNet checkpoint when it is given.

    A node with ``runs: NAME`` (an ablation row: OrientNet trained otherwise, e.g. without the
    magnetometer) takes its checkpoint from ``checkpoints["<kind>@NAME"]`` instead of ``<kind>``.
    A node with ``ensemble_runs: [NAME, ...]`` (an ensemble row, :class:`EnsembleMeasurements`) gets
    ``members`` from ``checkpoints["orientnet@NAME"]`` for each NAME, and is skipped without them.
    """
    available = checkpoint_map(checkpoints)
    methods: list[OrientationMethod] = []
    for key, node in cfg.items():
        runs, ensemble = node.get("runs"), [str(n) for n in node.get(ENSEMBLE_RUNS) or []]
        node = {k: v for k, v in node.items() if k not in ("runs", OPT_IN, ENSEMBLE_RUNS)}
        if ensemble:
            missing = [f"{ORIENTNET}{RUNS_SEPARATOR}{n}" for n in ensemble
                       if f"{ORIENTNET}{RUNS_SEPARATOR}{n}" not in available]
            if missing:
                log.info("methods.%s skipped: no %s checkpoint given", key, ", ".join(missing))
                continue
            node["members"] = [available[f"{ORIENTNET}{RUNS_SEPARATOR}{n}"] for n in ensemble]
        if "_target_" not in node:
            raise ValueError(f"methods.{key}: no _target_ (expected a class from {__name__})")
        cls = hydra.utils.get_class(node["_target_"])
        if not (isinstance(cls, type) and issubclass(cls, Method)):
            raise ValueError(f"methods.{key}: {node['_target_']} is not a Method (idol_lightning.methods.base)")
        required = cls.needs_checkpoint or (ORIENTNET if node.get("calibration") == "checkpoint" else None)
        overrides: dict[str, Any] = {"name": str(key)}
        if node.get("checkpoint") is None:
            def entry(kind: Optional[str]) -> Optional[str]:
                return kind if kind is None or runs is None else f"{kind}{RUNS_SEPARATOR}{runs}"

            if required is not None and entry(required) not in available:
                log.info("methods.%s skipped: no %s checkpoint given", key, entry(required))
                continue
            kind = entry(required or cls.uses_checkpoint)
            if kind in available:
                overrides["checkpoint"] = available[kind]
        methods.append(hydra.utils.instantiate(node, **overrides, _convert_="all"))
    return methods
