"""Orientation methods behind one interface, their magnetometer calibration, config and checkpoints."""
from __future__ import annotations

import math
from pathlib import Path

import hydra
import lightning
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from idol_lightning import geometry as G
from idol_lightning.metrics.alignment import aligned_errors
from idol_lightning.filters import GyroBiasEKF
from idol_lightning.filters import gyro_integration
from idol_lightning.calibration.magnetometer import MagCalibration, fit_ellipsoid
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.methods import orientation as om
from idol_lightning.inference import OrientationPredictor
from idol_lightning.models.gyro_denoiser import GyroDenoiser
from idol_lightning.models.orientnet import OrientNet
from idol_lightning.modules.gyro_denoising_module import GyroDenoisingModule
from idol_lightning.modules.orientation_module import OrientationModule

RATE = 100.0
GRAVITY = 9.80665
CONFIG_DIR = str(Path(__file__).resolve().parents[1] / "conf")
B_WORLD = np.array([0.0, 20.0, -40.0])  # µT, ENU: magnetic north along +y
HARD_IRON = np.array([180.0, -95.0, 240.0])  # µT, phone-like offsets
SOFT_IRON = np.array([[1.08, 0.04, -0.02], [0.04, 0.93, 0.03], [-0.02, 0.03, 1.01]])
API_YAW = 0.9  # rad, the API's reference frame relative to the ground truth's
GYRO_BIAS = [0.01, -0.008, 0.005]  # rad/s


def synthetic_trajectory(name: str = "building1/known/0", building: int = 1, seconds: float = 20.0,
                         seed: int = 0, calibration: bool = True, api: bool = True) -> Trajectory:
    """Exact acc and (hard/soft-iron distorted) mag from a known orientation; biased, noisy gyro.

    The device rotates about all axes in place (specific force = gravity), resting 1 s in every 5
    (from the start); the first 8 s, marked as the calibration segment, sweep enough directions for an ellipsoid fit.
    """
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE)
    t = 1.6e9 + np.arange(n) / RATE
    phase = rng.uniform(0, 2 * np.pi, 3)
    w = np.stack([1.2 * np.sin(0.9 * t + phase[0]), 1.0 * np.cos(0.7 * t + phase[1]),
                  1.1 * np.sin(0.5 * t + phase[2])], axis=1)
    w *= ((np.arange(n) / RATE) % 5.0 >= 1.0)[:, None]  # 1 s at rest, then 4 s of rotation
    q = gyro_integration(w, G.from_rotvec(rng.normal(size=3)), 1.0 / RATE)
    acc = G.quat_rotate(G.quat_conj(q), np.array([0.0, 0.0, GRAVITY]))
    mag = G.quat_rotate(G.quat_conj(q), B_WORLD) @ SOFT_IRON.T + HARD_IRON
    gyr = w + np.array(GYRO_BIAS) + 0.003 * rng.standard_normal(w.shape)
    q_api = G.quat_mul(G.from_yaw(np.array(API_YAW)), G.boxplus(q, 0.01 * rng.standard_normal((n, 3))))
    meta = TrajectoryMeta(name=name, dataset="idol", source=Path(f"{name}.feather"), building=building,
                          split="known", calibration=(float(t[0]), float(t[0] + 8.0)) if calibration else None,
                          has_calibration=calibration)
    return Trajectory(t=t, acc=acc, gyr=gyr, mag=mag, meta=meta, q_gt=q, q_api=q_api if api else None)


def save_checkpoint(path: Path, calibration: MagCalibration) -> Path:
    """An OrientNet checkpoint written without a Trainer, with what Lightning would store."""
    torch.manual_seed(0)
    module = OrientationModule(net=OrientNet(hidden_size=8, head_width=8), optimizer=None)
    hparams = dict(module.hparams)
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": hparams,
                "pytorch-lightning_version": lightning.__version__,
                "OrientationDataModule": {"calibrations": {"idol/building1": calibration.to_dict()}}}, path)
    return path


def angle_rms(q_gt, q) -> float:
    return float(np.sqrt(np.mean(np.sum(G.boxminus(q_gt, q) ** 2, axis=1))))


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def traj() -> Trajectory:
    return synthetic_trajectory()


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, traj) -> str:
    path = tmp_path_factory.mktemp("ckpt") / "orientnet.ckpt"
    return str(save_checkpoint(path, fit_ellipsoid(traj.mag)))


def all_methods(checkpoint: str) -> list[om.OrientationMethod]:
    return [om.ApiMethod(), om.GyroMethod(), *(om.ClassicalMethod(f) for f in sorted(om.FILTERS)),
            om.OrientNetMethod(checkpoint), om.OrientNetEkfMethod(checkpoint, q_scale=0.005)]


def test_every_method_returns_unit_quaternions_of_length_n(traj, checkpoint):
    methods = all_methods(checkpoint)
    assert [m.name for m in methods] == ["api", "gyro", "madgwick", "mahony", "muse", "vqf", "orientnet",
                                         "orientnet_ekf"]
    for method in methods:
        out = method(traj)
        assert out.q.shape == (len(traj), 4), method.name
        np.testing.assert_allclose(np.linalg.norm(out.q, axis=1), 1.0, atol=1e-9, err_msg=method.name)
        if method.name.startswith("orientnet"):
            assert out.cov.shape == (len(traj), 3, 3)
            assert (np.linalg.eigvalsh(out.cov) > 0).all(), method.name
        else:
            assert out.cov is None, method.name


def test_alignment_is_a_property_of_the_method(checkpoint):
    aligns = {m.name: m.align for m in all_methods(checkpoint)}
    assert aligns == {"api": "heading", "gyro": "none", "madgwick": "heading", "mahony": "heading",
                      "muse": "heading", "vqf": "heading", "orientnet": "none", "orientnet_ekf": "none"}
    assert om.BrossardMethod.align == "none"
    assert om.ClassicalMethod("vqf", align="start").align == "start"  # configurable per method
    with pytest.raises(ValueError, match="align must be one of"):
        om.ApiMethod(align="fit")


def test_relative_methods_start_from_the_true_orientation():
    traj = synthetic_trajectory(seconds=5.0)
    q_gt = traj.q_gt.copy()
    q_gt[:3] = np.nan  # ground truth starts late: integration is anchored at the first finite step
    traj = Trajectory(t=traj.t, acc=traj.acc, gyr=traj.gyr, mag=traj.mag, meta=traj.meta, q_gt=q_gt)
    q = om.GyroMethod()(traj).q
    assert G.angle_error(q_gt[3], q[3]) < 1e-12
    # The rest is plain integration over the timestamps' dt: relative rotations equal gyro_integration's.
    ref = gyro_integration(traj.gyr, np.array([1.0, 0, 0, 0]), np.diff(traj.t, prepend=traj.t[0]))
    rel = G.quat_mul(G.quat_conj(q[3]), q[-1])
    rel_ref = G.quat_mul(G.quat_conj(ref[3]), ref[-1])
    assert G.angle_error(rel, rel_ref) < 1e-9


@pytest.mark.parametrize("filter_name", sorted(om.FILTERS))
def test_calibrated_magnetometer_is_what_makes_the_filters_work(traj, filter_name):
    """On the trajectory's own ellipsoid fit the filters track the truth; on raw µT they do not."""
    def error(calibration):
        q = om.ClassicalMethod(filter_name, calibration=calibration)(traj).q
        aligned = G.quat_mul(G.quat_mul(traj.q_gt[0], G.quat_conj(q[0])), q)  # the scorer's "start"
        return angle_rms(traj.q_gt[500:], aligned[500:])

    calibrated, raw = error("auto"), error("none")
    assert calibrated < math.radians(3.0), calibrated
    assert raw > 3.0 * calibrated, (raw, calibrated)


def with_meta(traj: Trajectory, mag=None, **meta) -> Trajectory:
    return Trajectory(t=traj.t, acc=traj.acc, gyr=traj.gyr, mag=traj.mag if mag is None else mag,
                      meta=TrajectoryMeta(**{**traj.meta.__dict__, **meta}), q_gt=traj.q_gt)


def test_auto_calibration_prefers_the_segment_then_the_checkpoint_then_the_whole_trajectory(traj, checkpoint):
    auto, with_model = om.ClassicalMethod("vqf"), om.ClassicalMethod("vqf", checkpoint=checkpoint)
    segment = traj.t <= traj.meta.calibration[1]
    own = fit_ellipsoid(traj.mag[segment])
    for method in (auto, with_model):
        np.testing.assert_allclose(method.calibration_for(traj).offset, own.offset, atol=1e-9)
    field = np.linalg.norm(auto.magnetometer(traj), axis=1)
    # A sphere of the ellipsoid's volume: |B| scaled by the soft iron's volume change, in µT.
    np.testing.assert_allclose(field, np.linalg.norm(B_WORLD) * np.linalg.det(SOFT_IRON) ** (1 / 3), rtol=1e-6)
    # 0.3 s of segment cannot determine the ellipsoid: the model's calibration, or the whole trajectory.
    short = with_meta(traj, calibration=(traj.t[0], traj.t[0] + 0.3))
    model = OrientationPredictor.from_checkpoint(checkpoint).calibrations["idol/building1"]
    assert with_model.calibration_for(short).offset.tolist() == model.offset.tolist()
    np.testing.assert_allclose(auto.calibration_for(short).offset, fit_ellipsoid(traj.mag).offset, atol=1e-9)
    # A walk-like field turning in one plane only: without a checkpoint there is nothing to fit.
    planar = np.column_stack([np.cos(traj.t), np.sin(traj.t), np.zeros(len(traj))]) * 30.0
    walk = with_meta(traj, mag=planar, calibration=None, has_calibration=False)
    assert with_model.calibration_for(walk).offset.tolist() == model.offset.tolist()
    with pytest.raises(ValueError, match="cannot calibrate the magnetometer.*give the OrientNet checkpoint"):
        auto(walk)


def test_checkpoint_calibration_policy_uses_the_models_calibration(traj, checkpoint):
    method = om.ClassicalMethod("madgwick", calibration="checkpoint", checkpoint=checkpoint)
    cal = OrientationPredictor.from_checkpoint(checkpoint).calibration_for(traj)
    np.testing.assert_allclose(method.magnetometer(traj), cal.field_strength_uT * cal.apply(traj.mag))
    with pytest.raises(ValueError, match="needs an OrientNet checkpoint"):
        om.ClassicalMethod("madgwick", calibration="checkpoint")


def test_bad_method_arguments_fail_at_construction():
    with pytest.raises(ValueError, match="unknown filter 'madwick'"):
        om.ClassicalMethod("madwick")
    with pytest.raises(ValueError, match=r"unknown parameters \['beta'\]"):
        om.ClassicalMethod("madgwick", params={"beta": 0.1})
    with pytest.raises(ValueError, match=r"unknown parameters \['tauacc'\]"):
        om.ClassicalMethod("vqf", params={"tauacc": 3.0})
    with pytest.raises(ValueError, match="tau_mag"):
        om.ClassicalMethod("muse", params={"tau_mag": -1.0})
    with pytest.raises(ValueError, match="calibration must be one of"):
        om.ClassicalMethod("vqf", calibration="trajectory")
    with pytest.raises(ValueError, match="q_scale"):
        om.OrientNetEkfMethod("x.ckpt", q_scale=-1.0)


def test_api_needs_the_phone_orientation():
    traj = synthetic_trajectory(seconds=2.0, api=False)
    assert "q_api" in om.ApiMethod().unavailable(traj)
    with pytest.raises(ValueError, match="method 'api' cannot run"):
        om.ApiMethod()(traj)


def test_orientnet_ekf_differs_from_orientnet_and_follows_q_scale(checkpoint):
    traj = synthetic_trajectory(seconds=4.0)  # the EKF steps in Python: keep it short
    net = om.OrientNetMethod(checkpoint)(traj)
    ekf = om.OrientNetEkfMethod(checkpoint)(traj)
    ekf_tight = om.OrientNetEkfMethod(checkpoint, q_scale=1e-6)(traj)
    assert G.angle_error(net.q, ekf.q).max() > 1e-3
    # A smaller process noise trusts the gyro more: a smaller state covariance.
    assert np.trace(ekf_tight.cov[-1]) < np.trace(ekf.cov[-1])


def test_ekf_tuning_picks_the_grid_point_with_the_lowest_error_on_the_given_trajectories(checkpoint):
    trajectories = [synthetic_trajectory(seconds=3.0, seed=s) for s in (1, 2)]
    method = om.OrientNetEkfMethod(checkpoint, tune={"q_scale": [1e-2, 1e-6], "r_scale": [1.0, 30.0]})
    with pytest.raises(ValueError, match="was not tuned"):
        method(trajectories[0])
    info = method.tune_on(trajectories)
    assert set(info["grid"]) == {"0.01,1", "0.01,30", "1e-06,1", "1e-06,30"}
    assert info["rmse"] == min(info["grid"].values())
    assert (method.q_scale, method.r_scale) == (info["q_scale"], info["r_scale"]) and not method.needs_tuning
    # The chosen pair's RMSE is what the method then scores on those trajectories.
    errors = np.concatenate([aligned_errors(t, method(t).q) for t in trajectories])
    assert math.sqrt(np.mean(errors**2)) == pytest.approx(info["rmse"], rel=1e-6)
    with pytest.raises(ValueError, match="unknown keys"):
        om.OrientNetEkfMethod(checkpoint, tune={"Q": [1.0]})
    with pytest.raises(ValueError, match="r_scale > 0"):
        om.OrientNetEkfMethod(checkpoint, tune={"r_scale": [0.0]})
    assert om.OrientNetEkfMethod(checkpoint).tune_on(trajectories) is None  # nothing to tune
    # calibrate_sigma: the covariance is scaled so that |δ|² / tr P averages 1 on the tuning trajectories.
    calibrated = om.OrientNetEkfMethod(checkpoint, tune={"q_scale": [1e-6]}, calibrate_sigma=True)
    calibrated.tune_on(trajectories)
    outs = [calibrated(t) for t in trajectories]
    errors = np.concatenate([aligned_errors(t, o.q) for t, o in zip(trajectories, outs)])
    traces = np.concatenate([np.trace(o.cov, axis1=1, axis2=2) for o in outs])
    assert np.mean(errors**2 / traces) == pytest.approx(1.0, rel=1e-6) and calibrated.cov_scale != 1.0
    with pytest.raises(ValueError, match="calibrate_sigma needs tune"):
        om.OrientNetEkfMethod(checkpoint, calibrate_sigma=True)


def test_gyro_bias_option_fuses_with_the_bias_state_ekf(checkpoint):
    """``gyro_bias`` swaps the paper's EKF for GyroBiasEKF on the same OrientNet outputs."""
    traj = synthetic_trajectory(seconds=6.0)
    method = om.OrientNetEkfMethod(checkpoint, q_scale=1e-6, r_scale=3.0, gyro_bias={"bias_sigma": 0.05, "gate": 9.0})
    out = method(traj)
    q_net, cov_net = method.predictor.orientnet(traj)
    q, P, _ = GyroBiasEKF(q_scale=1e-6, r_scale=3.0, bias_sigma=0.05, gate=9.0)(
        traj.gyr[None], np.diff(traj.t, prepend=traj.t[0])[None], q_net[None], cov_net[None])
    np.testing.assert_allclose(out.q, q[0] / np.linalg.norm(q[0], axis=1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(out.cov, P[0], atol=1e-15)
    plain = om.OrientNetEkfMethod(checkpoint, q_scale=1e-6, r_scale=3.0)(traj)
    assert G.angle_error(plain.q, out.q).max() > 1e-4  # the bias state changes the estimate
    with pytest.raises(ValueError, match="gyro_bias has unknown keys"):
        om.OrientNetEkfMethod(checkpoint, gyro_bias={"walk": 1.0})
    with pytest.raises(ValueError, match="bias_sigma must be finite and >= 0"):
        om.OrientNetEkfMethod(checkpoint, gyro_bias={"bias_sigma": -1.0})
    with pytest.raises(ValueError, match="gate must be finite and > 0"):
        om.OrientNetEkfMethod(checkpoint, gyro_bias={"gate": 0.0})


def test_brossard_loads_its_checkpoint_and_integrates_the_denoised_gyro_from_the_truth(traj, tmp_path):
    """A denoiser whose (constant) correction is minus the synthetic gyro bias beats plain integration."""
    torch.manual_seed(0)
    module = GyroDenoisingModule(net=GyroDenoiser(channels=(4, 4, 4, 4)), optimizer=None)
    with torch.no_grad():  # the head's weights start at zero: its bias alone is the correction
        module.net.head.bias.copy_(-torch.tensor(GYRO_BIAS) / module.net.correction_scale)
    path = tmp_path / "brossard.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams),
                "pytorch-lightning_version": lightning.__version__}, path)
    method = om.BrossardMethod(str(path))
    q = method(traj).q
    assert method.name == "brossard" and method.module.net.config["channels"] == [4, 4, 4, 4]
    assert G.angle_error(traj.q_gt[0], q[0]) < 1e-12
    denoised, raw = angle_rms(traj.q_gt, q), angle_rms(traj.q_gt, om.GyroMethod()(traj).q)
    assert denoised < 0.3 * raw, (denoised, raw)


# ---------------------------------------------------------------------------------------- config


def methods_config():
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        return compose(config_name="train", overrides=["+methods=orientation"]).methods


def test_methods_config_composes_and_instantiates(checkpoint, caplog):
    cfg = methods_config()
    ablations = {f"{m}_{runs}" for m in ("orientnet", "orientnet_ekf_chosen")
                 for runs in ("magnetometer_off", "tbptt", "finetuned", "augmented")}  # rows with runs of their own
    assert set(cfg) == {"api", "gyro", "madgwick", "mahony", "vqf", "muse", "brossard", "orientnet",
                        "orientnet_ekf", "orientnet_ekf_chosen", "orientnet_ekf_tuned", "orientnet_ekf_bias",
                        "orientnet_ekf_sigma_model", "orientnet_ekf_chosen_accel", "orientnet_ensemble",
                        "orientnet_ekf_chosen_ensemble", *ablations}
    assert all("runs" in cfg[m] for m in ablations)
    assert all(cfg[m].ensemble_runs == ["orientnet_seed1"] for m in ("orientnet_ensemble", "orientnet_ekf_chosen_ensemble"))
    for node in cfg.values():
        hydra.utils.get_class(node._target_)
    with caplog.at_level("INFO", logger="idol_lightning.methods.registry"):
        methods = om.instantiate_methods(cfg)
    assert [m.name for m in methods] == ["api", "gyro", "madgwick", "mahony", "vqf", "muse"]
    assert "methods.orientnet skipped: no orientnet checkpoint" in caplog.text
    assert "methods.brossard skipped: no brossard checkpoint" in caplog.text
    by_name = {m.name: m for m in methods}
    assert by_name["madgwick"].params == {"gain": 0.041} and by_name["vqf"].params["tauMag"] == 9.0
    assert by_name["muse"].params["tau_static"] == 0.2

    assert all(by_name[f].checkpoint is None for f in ("madgwick", "mahony", "vqf", "muse"))
    learned = {m.name: m for m in om.instantiate_methods(cfg, checkpoint)}
    assert learned["orientnet"].checkpoint == checkpoint and learned["orientnet_ekf"].q_scale == 0.005
    assert learned["vqf"].checkpoint == checkpoint  # "auto" calibration may fall back to the model's
    cfg.vqf.calibration = "checkpoint"
    assert "vqf" not in [m.name for m in om.instantiate_methods(cfg)]
    cfg.vqf.calibration = "auto"
    assert isinstance(learned["orientnet_ekf"], om.OrientNetEkfMethod) and "brossard" not in learned
    both = om.instantiate_methods(cfg, {"orientnet": checkpoint, "brossard": "b.ckpt"})
    assert [m.name for m in both][-8:] == ["brossard", "orientnet", "orientnet_ekf", "orientnet_ekf_chosen",
                                           "orientnet_ekf_tuned", "orientnet_ekf_bias", "orientnet_ekf_sigma_model",
                                           "orientnet_ekf_chosen_accel"]
    assert "methods.orientnet_ensemble skipped: no orientnet@orientnet_seed1 checkpoint" in caplog.text
    assert learned["orientnet_ekf_bias"].gyro_bias == {"bias_walk": 1e-10, "bias_sigma": 0.02, "gate": 16.27}
    assert learned["orientnet_ekf_tuned"].needs_tuning and not learned["orientnet_ekf"].needs_tuning
    with pytest.raises(ValueError, match="unknown checkpoint kinds"):
        om.instantiate_methods(cfg, {"ronin": "x"})


# ------------------------------------------------------------------------------------ checkpoint


def test_checkpoint_loads_with_its_calibration(checkpoint, traj):
    predictor = OrientationPredictor.from_checkpoint(checkpoint)
    assert predictor.module.net.config["hidden_size"] == 8
    assert set(predictor.calibrations) == {"idol/building1"}
    other = synthetic_trajectory(name="building2/known/0", building=2, seconds=1.0)
    assert predictor.calibration_for(other) is predictor.calibrations["idol/building1"]  # the only one


def test_checkpoint_holds_the_network_arguments(tmp_path, traj):
    path = save_checkpoint(tmp_path / "as_is.ckpt", fit_ellipsoid(traj.mag))
    assert OrientationPredictor.from_checkpoint(path).module.net.config["head_width"] == 8
