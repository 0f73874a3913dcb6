"""Table 1's OrientNet + EKF: the filter variant and its numbers chosen on validation trajectories
(``OrientNetEkfChoiceMethod``), on synthetic trajectories whose right answer is known.

The network's output is replaced by the truth plus known noise (``σ = 0.1`` rad per axis, reported
as ``Σ = σ²·I``), so what each filter can make of it is known: with a strongly biased gyro only the
bias state removes the drift; with heading outliers in the measurements only a gate rides them out.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from idol_lightning import geometry as G
from idol_lightning.calibration.magnetometer import fit_ellipsoid
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods import orientation as om
from idol_lightning.evaluation.runner import tune_methods
from idol_lightning.metrics.alignment import aligned_errors
from idol_lightning.filters import GyroBiasEKF
from test_orientation_methods import CONFIG_DIR, GYRO_BIAS, save_checkpoint, synthetic_trajectory

pytestmark = pytest.mark.usefixtures("one_torch_thread")
SIGMA = 0.1  # rad, the fake network's error per axis
BIAS = {"bias_walk": 1e-10, "bias_sigma": 0.05}
VARIANTS = {"paper": None, "gate999": {"bias_walk": 0.0, "bias_sigma": 0.0, "gate": 16.27}, "bias": BIAS}
GRID = {"q_scale": [1e-4, 1e-6, 1e-8], "r_scale": [1.0, 10.0]}


def with_gyro(traj: Trajectory, bias) -> Trajectory:
    """``traj`` with its gyro bias (``GYRO_BIAS``) replaced by ``bias`` (rad/s)."""
    return Trajectory(t=traj.t, acc=traj.acc, gyr=traj.gyr - np.array(GYRO_BIAS) + np.array(bias), mag=traj.mag,
                      meta=traj.meta, q_gt=traj.q_gt)


def fake_network(outliers: bool):
    """``orientnet(traj)`` returning the truth ⊞ N(0, σ²) with ``Σ = σ²·I``; with ``outliers``, 1.5 s
    of every 8 s rotated 1.2 rad about the vertical (OrientNet's heading excursions), same Σ."""
    def orientnet(traj: Trajectory, calibration=None):
        rng = np.random.default_rng(list(traj.meta.name.encode()))  # its own noise per trajectory
        q = G.boxplus(traj.q_gt, SIGMA * rng.standard_normal((len(traj), 3)))
        if outliers:
            burst = (np.arange(len(traj)) % 800) >= 650
            q[burst] = G.quat_mul(G.from_rotvec(np.array([0.0, 0.0, 1.2])), q[burst])
        return q, np.broadcast_to(SIGMA**2 * np.eye(3), (len(traj), 3, 3)).copy()
    return orientnet


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("ckpt") / "orientnet.ckpt"
    return str(save_checkpoint(path, fit_ellipsoid(synthetic_trajectory(seconds=10.0).mag)))


@pytest.fixture
def network(checkpoint, monkeypatch):
    """Replace the checkpoint's OrientNet by :func:`fake_network` (``network(outliers)``)."""
    def use(outliers: bool) -> None:
        monkeypatch.setattr(om.orientnet_predictor(checkpoint), "orientnet", fake_network(outliers))
    return use


def validation(bias, seeds=(1, 2)) -> list[Trajectory]:
    return [with_gyro(synthetic_trajectory(name=f"building1/train/{s}", seconds=24.0, seed=s), bias) for s in seeds]


def search_minimum(info) -> float:
    return min(min(grid.values()) for grid in info["grid"].values())


@pytest.mark.parametrize("bias, outliers, winner", [
    ([0.06, -0.05, 0.04], False, "bias"),  # a strong gyro bias: only the bias state removes the drift
    ([0.0, 0.0, 0.0], True, "gate999"),    # an unbiased gyro, heading outliers: the gate, no bias state needed
])
def test_the_search_picks_the_variant_with_the_lowest_validation_rmse(checkpoint, network, bias, outliers, winner):
    network(outliers)
    trajectories = validation(bias)
    method = om.OrientNetEkfChoiceMethod(checkpoint, variants=VARIANTS, tune=GRID, calibrate_sigma=False)
    info = method.tune_on(trajectories)
    assert info["variant"] == winner, {k: v["rmse"] for k, v in info["variants"].items()}
    best = {name: v["rmse"] for name, v in info["variants"].items()}
    assert best[winner] < 0.8 * min(v for k, v in best.items() if k != winner), best  # a clear win
    # The choice is the minimum of the whole search, and the method then uses that variant and cell.
    assert info["rmse"] == search_minimum(info) == best[winner]
    cell = f"{info['q_scale']:g},{info['r_scale']:g}"
    assert info["grid"][winner][cell] == info["rmse"]
    assert method.gyro_bias == VARIANTS[winner] and (method.q_scale, method.r_scale) == (info["q_scale"], info["r_scale"])
    errors = np.concatenate([aligned_errors(t, method(t).q) for t in trajectories])
    assert math.sqrt(np.mean(errors**2)) == pytest.approx(info["rmse"], rel=1e-9)


def test_the_record_lists_every_variant_and_cell_and_the_choice(checkpoint, network):
    network(False)
    method = om.OrientNetEkfChoiceMethod(checkpoint, variants=VARIANTS, tune=GRID)
    info = method.tune_on(validation(GYRO_BIAS, seeds=(3,)))
    cells = {"0.0001,1", "0.0001,10", "1e-06,1", "1e-06,10", "1e-08,1", "1e-08,10"}
    assert set(info["grid"]) == set(info["variants"]) == set(VARIANTS)
    assert all(set(grid) == cells for grid in info["grid"].values())
    assert info["trajectories"] == ["building1/train/3"]
    assert info["gyro_bias"] == VARIANTS[info["variant"]] and info["cov_scale"] == method.cov_scale != 1.0
    assert {k: v["filter"] for k, v in info["variants"].items()} == {
        "paper": "the paper's EKF", "gate999": "no bias state, χ² gate 16.27", "bias": "bias state, no gate"}
    for name, v in info["variants"].items():  # each variant at its own best cell
        assert v["rmse"] == min(info["grid"][name].values()) == info["grid"][name][f"{v['q_scale']:g},{v['r_scale']:g}"]
    # The table's note names the choice and every variant's best score, and points at the whole grid.
    method = om.OrientNetEkfChoiceMethod(checkpoint, variants=VARIANTS, tune=GRID, name="orientnet_ekf_chosen")
    _, notes = tune_methods([method], validation(GYRO_BIAS, seeds=(3,)), "building1", out_dir=None)
    assert f"variant {info['variant']} ({info['variants'][info['variant']]['filter']})" in notes[0]
    assert "each variant at its best cell: paper " in notes[0] and ", bias " in notes[0]


def test_it_refuses_to_estimate_before_tuning_and_uses_only_the_trajectories_given(checkpoint, monkeypatch):
    """The test files never reach the search: the method cannot run before tune_on, and tune_on
    sees nothing but its argument (each OrientNet call is recorded)."""
    seen, fake = [], fake_network(False)

    def orientnet(traj, calibration=None):
        seen.append(traj.meta.name)
        return fake(traj)

    monkeypatch.setattr(om.orientnet_predictor(checkpoint), "orientnet", orientnet)
    method = om.OrientNetEkfChoiceMethod(checkpoint, variants=VARIANTS, tune=GRID)
    test = with_gyro(synthetic_trajectory(name="building1/known/9", seconds=6.0, seed=9), GYRO_BIAS)
    assert method.needs_tuning
    with pytest.raises(ValueError, match="was not tuned"):
        method(test)
    method.tune_on(validation(GYRO_BIAS, seeds=(4,)))
    assert seen == ["building1/train/4"] and not method.needs_tuning
    method(test)
    assert method.tuning["trajectories"] == ["building1/train/4"]  # running on test files changes no choice


def test_a_no_bias_state_variant_keeps_the_bias_at_zero():
    """``bias_sigma = bias_walk = 0``: the bias estimate stays exactly 0 whatever the gyro reads."""
    rng = np.random.default_rng(0)
    n = 300
    gyr = 0.05 + 0.3 * rng.standard_normal((1, n, 3))
    meas = G.boxplus(np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), 0.1 * rng.standard_normal((n, 3)))[None]
    R = np.broadcast_to(0.01 * np.eye(3), (1, n, 3, 3))
    _, _, b = GyroBiasEKF(bias_walk=0.0, bias_sigma=0.0, gate=11.34)(gyr, np.full((1, n), 0.01), meas, R)
    assert not b.any()


def test_a_grid_in_one_batch_equals_each_setting_alone():
    """Per-sequence settings: one batched call over a grid gives what each setting gives on its own."""
    rng = np.random.default_rng(1)
    n = 200
    gyr = np.broadcast_to(0.02 + 0.3 * rng.standard_normal((n, 3)), (3, n, 3))
    meas = np.broadcast_to(G.boxplus(np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), 0.1 * rng.standard_normal((n, 3))),
                           (3, n, 4))
    R = np.broadcast_to(0.01 * np.eye(3), (3, n, 3, 3))
    dt = np.full((3, n), 0.01)
    settings = {"q_scale": [1e-4, 1e-6, 1e-8], "r_scale": [1.0, 10.0, 3.0], "gate": [11.34, np.inf, 16.27]}
    q, P, b = GyroBiasEKF(**settings)(gyr, dt, meas, R)
    for i in range(3):
        one = {k: v[i] for k, v in settings.items()}
        q_i, P_i, b_i = GyroBiasEKF(**{**one, "gate": None if one["gate"] == np.inf else one["gate"]})(
            gyr[i:i + 1], dt[i:i + 1], meas[i:i + 1], R[i:i + 1])
        np.testing.assert_allclose(q[i], q_i[0], atol=1e-12)
        np.testing.assert_allclose(P[i], P_i[0], atol=1e-15)
    with pytest.raises(ValueError, match="q_scale has 3 values for a batch of 2 sequences"):
        GyroBiasEKF(q_scale=[1e-4, 1e-6, 1e-8])(gyr[:2], dt[:2], meas[:2], R[:2])


def test_bad_variants_fail_at_construction_with_one_line(checkpoint):
    with pytest.raises(ValueError, match="variants is empty"):
        om.OrientNetEkfChoiceMethod(checkpoint, variants={}, tune=GRID)
    with pytest.raises(ValueError, match=r"variants.bias has unknown keys \['sigma'\]"):
        om.OrientNetEkfChoiceMethod(checkpoint, variants={"bias": {"sigma": 0.02}}, tune=GRID)
    with pytest.raises(ValueError, match="variants.gated: .*gate must be finite and > 0"):
        om.OrientNetEkfChoiceMethod(checkpoint, variants={"gated": {"gate": -1.0}}, tune=GRID)
    with pytest.raises(ValueError, match="tune is required"):
        om.OrientNetEkfChoiceMethod(checkpoint, variants=VARIANTS, tune=None)


def test_the_config_row_is_the_chosen_method_right_after_the_papers_filter(checkpoint):
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        cfg = compose(config_name="train", overrides=["+methods=orientation"]).methods
    names = list(cfg)
    assert names[names.index("orientnet_ekf") + 1] == "orientnet_ekf_chosen"
    methods = {m.name: m for m in om.instantiate_methods(cfg, checkpoint)}
    chosen = methods["orientnet_ekf_chosen"]
    assert isinstance(chosen, om.OrientNetEkfChoiceMethod) and chosen.needs_tuning and chosen.calibrate_sigma
    assert set(chosen.variants) == {"paper", "gate99", "gate999", "bias", "bias_gate99", "bias_gate999"}
    assert chosen.variants["paper"] is None and chosen.variants["bias_gate999"]["gate"] == 16.27
    # Its grid holds the ablation rows' grids, so its validation RMSE is never above theirs.
    for ablation in ("orientnet_ekf_tuned", "orientnet_ekf_bias"):
        for key in ("q_scale", "r_scale"):
            assert set(methods[ablation].grid[key]) <= set(chosen.grid[key]), (ablation, key)
    assert methods["orientnet_ekf_bias"].gyro_bias in chosen.variants.values()


def test_the_accelerometer_variant_removes_a_network_tilt_error(checkpoint, monkeypatch):
    """A network whose tilt is 8° off (about the world x axis) at every step: the variants with the
    accelerometer tilt update (exact gravity in these trajectories) win the search and remove most of
    the error; the filters without it keep it."""
    fake = fake_network(False)
    tilt = G.from_rotvec(np.array([np.radians(8.0), 0.0, 0.0]))

    def orientnet(traj, calibration=None):
        q, cov = fake(traj)
        return G.quat_mul(tilt[None], q), cov

    monkeypatch.setattr(om.orientnet_predictor(checkpoint), "orientnet", orientnet)
    accel = {"bias_accel": {**BIAS, "accel_sigma": 0.5, "accel_gate": 1.0}}
    method = om.OrientNetEkfChoiceMethod(checkpoint, variants={**VARIANTS, **accel}, tune=GRID, calibrate_sigma=False)
    info = method.tune_on(validation(GYRO_BIAS))
    best = {name: v["rmse"] for name, v in info["variants"].items()}
    assert info["variant"] == "bias_accel" and best["bias_accel"] < 0.5 * best["bias"], best
    assert min(best["paper"], best["gate999"], best["bias"]) > np.radians(6.0), best
    assert info["variants"]["bias_accel"]["filter"] == (
        "bias state, no gate, accelerometer tilt σ 0.5 m/s² within 1 m/s² of g")
    with pytest.raises(ValueError, match=r"variants.a has unknown keys \['accel'\]"):
        om.OrientNetEkfChoiceMethod(checkpoint, variants={"a": {"accel": 1.0}}, tune=GRID)


def test_the_accelerometer_row_is_opt_in_and_every_variant_has_the_update(checkpoint):
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        cfg = compose(config_name="train", overrides=["+methods=orientation"]).methods
    assert cfg.orientnet_ekf_chosen_accel.opt_in
    methods = {m.name: m for m in om.instantiate_methods(cfg, checkpoint)}
    accel = methods["orientnet_ekf_chosen_accel"]
    assert isinstance(accel, om.OrientNetEkfChoiceMethod) and len(accel.variants) == 6
    assert {v["accel_sigma"] for v in accel.variants.values()} == {0.5, 2.0, 8.0}
    assert accel.grid == methods["orientnet_ekf_chosen"].grid
