"""Orientation baselines: frame conventions, convergence on synthetic data, MUSE internals, BROAD."""
import math

import numpy as np
from conftest import BROAD_ROOT
import pytest

from idol_lightning import geometry as G
from idol_lightning.filters import (
    MuseParams, gyro_integration, madgwick, mahony, muse, static_mask, triad, vqf_filter)

RATE = 100.0
GRAVITY = 9.80665
BROAD_FILE = BROAD_ROOT / "02_undisturbed_slow_rotation_B.hdf5"


def _synthetic(declination: float = 0.0, seconds: float = 40.0, seed: int = 0):
    """A device at rest for 2 s, then rotating slowly with pauses; exact acc/mag, biased noisy gyro.

    World ENU, z up; Earth field 20 µT horizontal (towards magnetic north, ``declination`` rad east
    of y) and 40 µT down. Rotating about its own centre, so the specific force is gravity only.
    """
    n = int(seconds * RATE)
    t = np.arange(n) / RATE
    w = np.stack([0.5 * np.sin(0.5 * t), 0.4 * np.cos(0.3 * t), 0.6 * np.sin(0.2 * t + 1.0)], axis=1)
    w *= ((np.sin(2 * np.pi * t / 15.0) > -0.3) & (t > 2.0))[:, None]
    q0 = G.from_rotvec(np.array([0.3, -0.2, 1.0]))
    q = gyro_integration(w, q0, 1.0 / RATE)
    b_world = np.array([20.0 * math.sin(declination), 20.0 * math.cos(declination), -40.0])
    acc = G.quat_rotate(G.quat_conj(q), np.array([0.0, 0.0, GRAVITY]))
    mag = G.quat_rotate(G.quat_conj(q), b_world)
    rng = np.random.default_rng(seed)
    gyr = w + np.array([0.01, -0.008, 0.005]) + 0.003 * rng.standard_normal(w.shape)
    return acc, gyr, mag, q


def _deg(q_true, q_est):
    return np.degrees(np.linalg.norm(G.boxminus(q_true, q_est), axis=-1))


def _rms(e):
    return float(np.sqrt(np.mean(np.square(e))))


def _align_yaw(q_est, q_true, window: int):
    """Rotate ``q_est``'s world frame about z so its mean heading over the first samples matches."""
    d = np.angle(np.exp(1j * (G.yaw_of(q_true[:window]) - G.yaw_of(q_est[:window]))).mean())
    return G.quat_mul(G.from_yaw(np.array(d)), q_est)


FILTERS = {
    "madgwick": lambda a, g, m, r: madgwick(a, g, m, r),
    "mahony": lambda a, g, m, r: mahony(a, g, m, r),
    "vqf": lambda a, g, m, r: vqf_filter(a, g, m, r),
    "vqf_offline": lambda a, g, m, r: vqf_filter(a, g, m, r, offline=True),
    "muse": lambda a, g, m, r: muse(a, g, m, r),
}
# RMS error (deg) after 5 s on the synthetic case; MUSE has no gyro bias estimate, so the bias drifts
# about the field axis while moving until the next rest.
# Measured: Madgwick 0.30, Mahony 0.64, VQF 0.10, offline VQF 0.04, MUSE 0.88, gyro integration 7.2.
SYNTHETIC_RMS_DEG = {"madgwick": 1.0, "mahony": 1.5, "vqf": 0.5, "vqf_offline": 0.3, "muse": 2.0}


@pytest.fixture(scope="module")
def synthetic():
    return _synthetic()


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_filters_follow_the_truth_in_enu_without_alignment(name, synthetic):
    """Field north along +y: each filter's own world frame is ENU, so no alignment is needed.

    This pins the libraries' conventions (scalar first, sensor → earth, Madgwick's NWU turned ENU).
    """
    acc, gyr, mag, q = synthetic
    q_est = FILTERS[name](acc, gyr, mag, RATE)
    assert q_est.shape == q.shape
    np.testing.assert_allclose(np.linalg.norm(q_est, axis=1), 1.0, atol=1e-9)
    err = _deg(q, q_est)[500:]
    assert _rms(err) < SYNTHETIC_RMS_DEG[name], (name, _rms(err))
    assert err.max() < 3.0 * SYNTHETIC_RMS_DEG[name] + 1.0, (name, err.max())
    gyro_err = _deg(q, gyro_integration(gyr, q[0], 1.0 / RATE))[500:]
    assert _rms(gyro_err) > 3.0 * _rms(err)  # the correction matters: integration alone drifts


@pytest.mark.parametrize("name", ["madgwick", "vqf", "muse"])
def test_heading_is_magnetic_north_and_initial_yaw_alignment_recovers_it(name):
    """With a 25° declination the filters' y axis is magnetic north: a constant yaw from the truth."""
    declination = math.radians(25.0)
    acc, gyr, mag, q = _synthetic(declination=declination, seconds=15.0)
    q_est = FILTERS[name](acc, gyr, mag, RATE)
    # Magnetic north lies d east of ENU's y, so headings in the filter's frame are larger by d:
    # q_est ≈ yaw(d) ⊗ q.
    offset = G.yaw_of(q_est[:100]) - G.yaw_of(q[:100])
    assert np.degrees(np.abs(np.angle(np.exp(1j * (offset - declination))))).max() < 1.0
    err = _deg(q, _align_yaw(q_est, q, 100))[500:]
    assert _rms(err) < SYNTHETIC_RMS_DEG[name], (name, _rms(err))


def test_six_axis_variants_keep_tilt():
    acc, gyr, mag, q = _synthetic(seconds=15.0)
    up = np.array([0.0, 0.0, 1.0])
    for q_est in (madgwick(acc, gyr, None, RATE), mahony(acc, gyr, None, RATE), vqf_filter(acc, gyr, None, RATE)):
        # Tilt error: angle between the true and estimated device-frame "up".
        u_true = G.quat_rotate(G.quat_conj(q), up)
        u_est = G.quat_rotate(G.quat_conj(q_est), up)
        tilt = np.degrees(np.arccos(np.clip((u_true * u_est).sum(1), -1.0, 1.0)))[500:]
        assert _rms(tilt) < 1.5


def test_gyro_integration_convention_and_inputs():
    w = np.array([[9.0, 9.0, 9.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])  # gyr[0] unused
    q = gyro_integration(w, np.array([1.0, 0.0, 0.0, 0.0]), 0.5)
    np.testing.assert_allclose(G.yaw_of(q), [0.0, 0.5, 1.0], atol=1e-12)
    q_dt = gyro_integration(w, np.array([1.0, 0.0, 0.0, 0.0]), np.array([7.0, 0.5, 0.25]))
    np.testing.assert_allclose(G.yaw_of(q_dt), [0.0, 0.5, 0.75], atol=1e-12)
    with pytest.raises(ValueError, match="gyro_integration: 'q0'"):
        gyro_integration(w, np.zeros(4), 0.01)


def test_bad_inputs_name_the_function_and_the_array():
    acc, gyr, mag, _ = _synthetic(seconds=1.0)
    with pytest.raises(ValueError, match="madgwick: 'mag' has 99 rows"):
        madgwick(acc, gyr, mag[:99], RATE)
    bad = gyr.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="vqf_filter: 'gyr' has 1 non-finite rows"):
        vqf_filter(acc, bad, mag, RATE)
    with pytest.raises(ValueError, match="muse: rate_hz"):
        muse(acc, gyr, mag, 0.0)
    with pytest.raises(ValueError, match="mahony: 'acc' must have shape"):
        mahony(acc[:, :2], gyr, mag, RATE)
    with pytest.raises(ValueError, match="tau_mag"):
        MuseParams(tau_mag=0.0)


# ---------------------------------------------------------------------------------------------------
# MUSE internals


def test_static_mask_needs_a_full_calm_window():
    n = 300
    acc = np.tile([0.0, 0.0, GRAVITY], (n, 1))
    gyr = np.zeros((n, 3))
    gyr[100:150] = [0.0, 0.5, 0.0]  # moving
    acc[200] = [0.0, 0.0, GRAVITY + 2.0]  # one jolt
    params = MuseParams(static_window=0.3)
    s = static_mask(acc, gyr, RATE, params)
    assert not s[:29].any() and s[29:100].all()  # the window must fill first
    assert not s[100:179].any() and s[179:200].all()
    assert not s[200:230].any() and s[230:].all()


def test_triad_is_exact_for_noise_free_vectors():
    q = G.from_rotvec(np.random.default_rng(3).standard_normal((20, 3)))
    b_world = np.array([0.0, 22.0, -41.0])
    acc = G.quat_rotate(G.quat_conj(q), np.array([0.0, 0.0, GRAVITY]))
    mag = G.quat_rotate(G.quat_conj(q), b_world)
    assert _deg(q, triad(acc, mag)).max() < 1e-9


def _muse_reference(acc, gyr, mag, rate, params):
    """Per-sample MUSE written with the geometry operators, to check the fast implementation."""
    dt = 1.0 / rate
    m_hat = mag / np.linalg.norm(mag, axis=1, keepdims=True)
    n0 = max(1, int(round(params.init_window * rate)))
    q = triad(acc[:n0].mean(0), m_hat[:n0].mean(0))
    m_ref = G.quat_rotate(q, m_hat[:n0].mean(0))
    m_ref /= np.linalg.norm(m_ref)
    a_mag, a_static = 1 - math.exp(-dt / params.tau_mag), 1 - math.exp(-dt / params.tau_static)
    static = static_mask(acc, gyr, rate, params)
    out = [q]
    for k in range(1, len(acc)):
        q = G.boxplus(q, gyr[k] * dt)
        if static[k]:
            target, alpha = triad(acc[k], m_hat[k]), a_static
        else:
            v = G.quat_rotate(q, m_hat[k])
            axis = np.cross(v, m_ref)
            r = G.from_rotvec(axis / np.linalg.norm(axis) * math.atan2(np.linalg.norm(axis), v @ m_ref))
            target, alpha = G.quat_mul(r, q), a_mag
        q = G.boxplus(q, alpha * G.boxminus(target, q))
        out.append(q)
    return np.array(out)


def test_muse_fast_recursion_matches_the_per_sample_definition():
    acc, gyr, mag, _ = _synthetic(seconds=4.0)
    sl = slice(150, 400)  # rest, then motion
    params = MuseParams(correction_rate_hz=None)
    fast = muse(acc[sl], gyr[sl], mag[sl], RATE, params)
    ref = _muse_reference(acc[sl], gyr[sl], mag[sl], RATE, params)
    assert _deg(ref, fast).max() < 1e-8


def test_muse_block_corrections_approximate_per_sample_ones(synthetic):
    acc, gyr, mag, q = synthetic
    per_sample = muse(acc, gyr, mag, RATE, MuseParams(correction_rate_hz=None))
    blocked = muse(acc, gyr, mag, RATE, MuseParams(correction_rate_hz=20.0))
    assert _deg(per_sample, blocked).max() < 0.5
    assert _deg(q, muse(acc, gyr - np.array([0.01, -0.008, 0.005]), mag, RATE))[300:].max() < 0.5


# ---------------------------------------------------------------------------------------------------
# Real data: BROAD trial 02 (slow rotation), rest then motion


@pytest.fixture(scope="module")
def broad():
    h5py = pytest.importorskip("h5py")
    if not BROAD_FILE.exists():
        pytest.skip(f"{BROAD_FILE} not available")
    with h5py.File(BROAD_FILE, "r") as f:
        rate = float(f.attrs["sampling_rate"])
        sl = slice(10_000, 15_000)  # 5 s rest, then ~12 s of slow rotation
        data = tuple(np.asarray(f[k][sl]) for k in ("imu_acc", "imu_gyr", "imu_mag", "opt_quat"))
    assert np.isfinite(data[3]).all()
    return (*data, rate)


# RMS error (deg) after initial heading alignment, with margin over what was measured: VQF 0.67,
# offline VQF 0.95, Madgwick 1.31, Mahony 1.21, MUSE 1.67, gyro integration 3.18.
BROAD_RMS_DEG = {"madgwick": 2.5, "mahony": 2.5, "vqf": 1.2, "vqf_offline": 1.5, "muse": 2.5}


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_filters_on_broad(name, broad):
    acc, gyr, mag, q_opt, rate = broad
    q_est = FILTERS[name](acc, gyr, mag, rate)
    assert q_est.shape == (len(acc), 4)
    np.testing.assert_allclose(np.linalg.norm(q_est, axis=1), 1.0, atol=1e-9)
    err = _deg(q_opt, _align_yaw(q_est, q_opt, 100))
    assert _rms(err) < BROAD_RMS_DEG[name], (name, _rms(err))
    gyro_err = _deg(q_opt, gyro_integration(gyr, q_opt[0], 1.0 / rate))
    if name == "vqf":
        assert _rms(err) < 0.5 * _rms(gyro_err)
