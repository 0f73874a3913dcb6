"""Every orientation method of Table 1 behind one interface (docs/methods.md, docs/metrics.md), and the
orientation sources that rotate the IMU into the world frame for the position methods.

A method is a callable object ``method(traj) -> MethodOutput`` with a ``name`` and an ``align`` mode
the scorer applies (:mod:`~idol_lightning.methods.orientation.base`). Built from
``conf/methods/orientation.yaml`` by :func:`~idol_lightning.methods.registry.instantiate_methods`,
which fills in checkpoints and skips learned methods that have none.

- :mod:`.phone_api`: the phone's own orientation; :mod:`.classical`: gyro integration, Madgwick,
  Mahony, VQF, MUSE; :mod:`.brossard`: Brossard et al.'s learned gyro denoiser;
- :mod:`.orientnet`: OrientNet alone and OrientNet + EKF; :mod:`.ekf_choice`: the EKF chosen on
  validation trajectories (Table 1's row) and its σ-model variant; :mod:`.ensemble`: deep ensembles;
- :mod:`.sources`: ground truth, API or learned orientation as a position model's input.
"""
from idol_lightning.methods.base import MethodOutput
from idol_lightning.methods.orientation.base import (
    BROSSARD, ORIENTNET, POSITION, OrientationMethod, orientnet_predictor, with_ground_truth,
)
from idol_lightning.methods.orientation.brossard import BrossardMethod, brossard
from idol_lightning.methods.orientation.classical import (
    CALIBRATION_POLICIES, FILTERS, ClassicalMethod, GyroMethod, segment_calibration, whole_trajectory_calibration,
)
from idol_lightning.methods.orientation.ekf_choice import OrientNetEkfChoiceMethod, OrientNetEkfSigmaModelMethod
from idol_lightning.methods.orientation.ensemble import (
    EnsembleMeasurements, OrientNetEkfEnsembleMethod, OrientNetEnsembleMethod, ensemble_moments,
)
from idol_lightning.methods.orientation.orientnet import (
    GRID_BATCH, OrientNetEkfMethod, OrientNetMethod, checked_filter, describe_filter,
)
from idol_lightning.methods.orientation.phone_api import ApiMethod
from idol_lightning.methods.registry import ENSEMBLE_RUNS, RUNS_SEPARATOR, checkpoint_map, instantiate_methods

__all__ = ["BROSSARD", "CALIBRATION_POLICIES", "ENSEMBLE_RUNS", "FILTERS", "GRID_BATCH", "ORIENTNET", "POSITION",
           "RUNS_SEPARATOR", "ApiMethod", "BrossardMethod", "ClassicalMethod", "EnsembleMeasurements", "GyroMethod",
           "MethodOutput", "OrientNetEkfChoiceMethod", "OrientNetEkfEnsembleMethod", "OrientNetEkfMethod",
           "OrientNetEkfSigmaModelMethod", "OrientNetEnsembleMethod", "OrientNetMethod", "OrientationMethod", "brossard",
           "checked_filter", "checkpoint_map", "describe_filter", "ensemble_moments", "instantiate_methods",
           "orientnet_predictor", "segment_calibration", "whole_trajectory_calibration", "with_ground_truth"]
