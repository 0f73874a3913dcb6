"""A deep ensemble of OrientNets as the measurement (beyond the paper): the members' chordal mean and a
covariance made of their own Σ plus their disagreement, alone or through Table 1's EKF choice."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods.orientation.base import orientnet_predictor
from idol_lightning.methods.orientation.ekf_choice import OrientNetEkfChoiceMethod
from idol_lightning.methods.orientation.orientnet import OrientNetMethod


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
