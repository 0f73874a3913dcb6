"""Table 1's OrientNet + EKF: the filter variant and its ``(q_scale, r_scale)`` chosen on validation
trajectories (docs/methods.md, "How the EKF is chosen"), and the same fed a re-predicted covariance."""
from __future__ import annotations

import logging
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods.orientation.base import with_ground_truth
from idol_lightning.methods.orientation.orientnet import OrientNetEkfMethod, checked_filter, describe_filter, grid_keys

log = logging.getLogger(__name__)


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
                       "grid": {name: grid_keys(grid) for name, grid in grids.items()}}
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
