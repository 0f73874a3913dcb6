"""A phone OS's online hard-iron estimate: batch sphere fits that re-learn, whatever the field does.

Phones correct the magnetometer's hard iron in the background, with no calibration gesture. The
published Android implementation (Google's CHRE ``calibration/magnetometer/mag_cal.c``, its
current tuning; the ChromeOS EC ``common/mag_cal.c`` and CHRE's ``MAG_CAL_ORIGINAL_TUNING`` are
looser: 1–2 s, ratio 25, 10–80 µT), read through this project's code search, works in *tumbling
batches*: it accumulates raw readings for at least ``BATCH_S`` seconds (``MIN_BATCH_WINDOW`` 3 s,
``MIN_BATCH_SIZE`` 25 samples), then

1. tests the batch's spread: the eigenvalues ``λ`` of the readings' covariance (µT²) must have
   ``λ_max / λ_min < MAX_EIGEN_RATIO`` (15) and ``√Σλ`` (the RMS spread, µT) inside
   ``EIGEN_MAG_UT`` (20–70 µT): the phone must have turned through enough of the sphere;
2. fits a sphere (Kåsa's linear least squares) and accepts its centre as the new hard iron when
   the radius lies inside ``FIT_RADIUS_UT`` (20–70 µT);
3. starts the next batch, whatever the outcome.

Nothing checks the fitted radius against the local Earth field or the batch's fit residual, so a
batch gathered while the phone turns inside a building's field anomaly (whose field changes along
the path) is accepted with a wrong centre, and the error stays until the next accepted batch
re-learns it: the behaviour this module reproduces. Until the first accepted batch the estimate is
the one the phone stored from before (``start``). Units µT, device frame, causal: an estimate
applies from the sample after its batch.
"""
from __future__ import annotations

import numpy as np

from idol_lightning.data.simulator.motion import RATE

BATCH_S = 3.0  # s, CHRE mag_cal MIN_BATCH_WINDOW
MAX_EIGEN_RATIO = 15.0  # λ_max / λ_min of a batch's covariance (CHRE MAX_EIGEN_RATIO)
EIGEN_MAG_UT = (20.0, 70.0)  # µT, RMS spread √Σλ of a batch (CHRE MIN_EIGEN_MAG, MAX_EIGEN_MAG)
FIT_RADIUS_UT = (20.0, 70.0)  # µT, accepted sphere radius (CHRE MIN_FIT_MAG, MAX_FIT_MAG)


def sphere_fits(batches: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kåsa sphere fit of each batch ``(B, n, 3)`` µT: centres ``(B, 3)`` and radii ``(B,)`` µT (NaN if singular).

    Solves ``|m|² = 2 c·m + (r² − |c|²)`` in the least-squares sense, batch by batch.
    """
    a = np.concatenate([2.0 * batches, np.ones(batches.shape[:2] + (1,))], axis=-1)  # (B, n, 4)
    b = np.sum(batches**2, axis=-1)  # (B, n)
    ata = np.einsum("bni,bnj->bij", a, a)
    atb = np.einsum("bni,bn->bi", a, b)
    singular = np.abs(np.linalg.det(ata)) < 1e-300
    ata[singular] = np.eye(4)
    x = np.linalg.solve(ata, atb[..., None])[..., 0]
    centre = x[:, :3]
    radius = np.sqrt(np.maximum(x[:, 3] + np.sum(centre**2, axis=-1), 0.0))
    centre[singular], radius[singular] = np.nan, np.nan
    return centre, radius


def batch_acceptance(batches: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which batches ``(B, n, 3)`` pass the spread test and give an accepted radius: ``(accepted (B,), centres (B, 3))``."""
    eig = np.linalg.eigvalsh(np.einsum("bni,bnj->bij", batches - batches.mean(1, keepdims=True),
                                       batches - batches.mean(1, keepdims=True)) / batches.shape[1])
    spread = np.sqrt(np.maximum(eig.sum(-1), 0.0))
    ratio_ok = eig[:, 0] * MAX_EIGEN_RATIO > eig[:, -1]
    spread_ok = (spread > EIGEN_MAG_UT[0]) & (spread < EIGEN_MAG_UT[1])
    centre, radius = sphere_fits(batches)
    radius_ok = (radius > FIT_RADIUS_UT[0]) & (radius < FIT_RADIUS_UT[1])
    return ratio_ok & spread_ok & radius_ok, centre


def online_hard_iron(mag: np.ndarray, start: np.ndarray, rate: float = RATE) -> tuple[np.ndarray, np.ndarray]:
    """The OS's hard-iron estimate at every sample ``(N, 3)`` µT from raw readings ``mag (N, 3)`` µT.

    ``start`` (µT) is the estimate stored before the recording; batches of ``BATCH_S`` at ``rate``
    Hz that pass :func:`batch_acceptance` replace it from the sample after the batch. Also returns
    the sample indices at which an accepted estimate took effect.
    """
    n = len(mag)
    size = int(round(BATCH_S * rate))
    count = n // size
    estimate = np.empty((n, 3))
    estimate[:] = np.asarray(start, dtype=np.float64)
    if count == 0:
        return estimate, np.zeros(0, dtype=int)
    accepted, centres = batch_acceptance(np.asarray(mag[:count * size], dtype=np.float64).reshape(count, size, 3))
    kept = np.flatnonzero(accepted)
    changes = (kept + 1) * size  # the first sample after each accepted batch
    latest = np.searchsorted(changes, np.arange(n), side="right") - 1  # -1: no accepted batch yet
    later = latest >= 0
    estimate[later] = centres[kept[latest[later]]]
    return estimate, changes[changes < n]
