"""Physics-preserving augmentation of OrientNet's training windows
(idol_lightning/data/orientation_augmentation.py): the yaw of walk and building with the Earth's field
fixed, the time warp, the truth-gap filling, and the wiring (training windows only, reproducible)."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from scipy.spatial.transform import Rotation

from conftest import BROAD_ROOT, CONFIG_DIR
from idol_lightning.config_schema import ConfigError
from idol_lightning.data.orientation_augmentation import (
    AugmentationConfig,
    AugmentationSampler,
    AugmentedWindowDataset,
    SiteField,
    fill_truth_gaps,
    gyro_lag,
    rotate_about_vertical,
    warp_window,
    yaw_rotation,
)
from idol_lightning.data.windows import WindowDataset
from idol_lightning.geometry import angle_error, integrate_gyro
from idol_lightning.utils.resumable_sampler import ResumableRandomSampler

REPO = Path(__file__).resolve().parents[1]
E_Z = np.array([0.0, 0.0, 1.0])


def _quat(rot: Rotation) -> np.ndarray:
    return rot.as_quat(scalar_first=True)


def _rot(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(q, scalar_first=True)


def _earth(rng: np.random.Generator) -> np.ndarray:
    """A unit Earth field: random heading, inclination 50–75° (pointing down)."""
    heading, dip = rng.uniform(-np.pi, np.pi), np.radians(rng.uniform(50, 75))
    return np.array([np.cos(dip) * np.cos(heading), np.cos(dip) * np.sin(heading), -np.sin(dip)])


# -------------------------------------------------------------------- yaw: the physics
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_yaw_without_anomaly_reads_what_a_simulated_device_reads(seed):
    rng = np.random.default_rng(seed)
    rot, e, psi = Rotation.random(500, random_state=seed), _earth(rng), rng.uniform(0, 2 * np.pi)
    mag = rot.inv().apply(e)  # a device at R in the field e, no anomaly
    q_new, mag_new = rotate_about_vertical(_quat(rot), mag, psi, e)
    turned = Rotation.from_matrix(yaw_rotation(psi)) * rot  # R' = R_z(ψ) R
    np.testing.assert_allclose(angle_error(q_new, _quat(turned)), 0.0, atol=1e-7)
    np.testing.assert_allclose(mag_new, turned.inv().apply(e), atol=1e-12)  # what a device at R' reads
    np.testing.assert_allclose(np.linalg.norm(mag_new, axis=1), np.linalg.norm(mag, axis=1), atol=1e-12)


def test_yaw_turns_the_anomaly_with_the_building_and_a_magnet_with_the_device():
    rng = np.random.default_rng(3)
    rot, e, psi = Rotation.random(300, random_state=3), _earth(rng), 1.1
    anomaly = 0.3 * rng.normal(size=(300, 3))  # world frame, at each sample's place
    _, mag_new = rotate_about_vertical(_quat(rot), rot.inv().apply(e + anomaly), psi, e)
    turned = Rotation.from_matrix(yaw_rotation(psi)) * rot
    world_new = e + anomaly @ yaw_rotation(psi).T  # b' = e + R_z(ψ) d
    np.testing.assert_allclose(mag_new, turned.inv().apply(world_new), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(mag_new, axis=1), np.linalg.norm(world_new, axis=1), atol=1e-12)
    magnet = np.array([0.2, -0.5, 0.1])  # fixed to the device (BROAD's attached-magnet trials)
    _, mag_new = rotate_about_vertical(_quat(rot), rot.inv().apply(e) + magnet, psi, e)
    np.testing.assert_allclose(mag_new, turned.inv().apply(e) + magnet, atol=1e-12)


def test_yaw_zero_and_a_vertical_field_change_no_reading():
    rot = Rotation.random(50, random_state=4)
    q, mag = _quat(rot), np.random.default_rng(4).normal(size=(50, 3))
    q0, mag0 = rotate_about_vertical(q, mag, 0.0, _earth(np.random.default_rng(5)))
    np.testing.assert_allclose(mag0, mag, atol=1e-15)
    np.testing.assert_allclose(angle_error(q0, q), 0.0, atol=1e-7)
    _, mag_v = rotate_about_vertical(q, mag, 2.0, np.array([0.0, 0.0, -0.9]))  # R_z(−ψ) − I kills the vertical
    np.testing.assert_allclose(mag_v, mag, atol=1e-15)


# --------------------------------------------------------------- time warp: the physics
DT, N, G = 0.01, 2000, 9.80665
FIELD = np.array([0.0, 0.35, -0.93])


def _orientation(t: np.ndarray) -> Rotation:
    yaw, pitch, roll = 0.3 * t + 0.8 * np.sin(0.7 * t), 0.4 * np.sin(0.5 * t + 1.0), 0.3 * np.cos(0.9 * t)
    return Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], axis=1))


def _position(t: np.ndarray, order: int = 0) -> np.ndarray:
    """``p(t)`` (m) and its derivatives (``order`` 2: the acceleration)."""
    w = np.array([0.6, 0.4, 1.1])
    amp = np.array([2.0, 1.5, 0.2]) * (-(w ** 2)) ** (order // 2)
    phase = np.array([0.0, np.pi / 2, 0.0])
    return amp * np.sin(w * t[:, None] + phase)


def _sensors(t: np.ndarray, speed: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``x = [a / g, ω, m]`` and ``q`` of a device moving through ``p(s t)``, ``R(s t)``: what the motion
    played at speed ``s`` reads (analytic up to a 1e-6 s central difference for ω)."""
    tau, h = speed * t, 1e-6
    rot = _orientation(tau)
    omega = (_orientation(tau - h).inv() * _orientation(tau + h)).as_rotvec() / (2 * h)  # body rate at τ
    acc = rot.inv().apply(speed ** 2 * _position(tau, 2) / G + E_Z)
    p = _position(tau)
    anomaly = 0.2 * np.stack([np.sin(p[:, 1]), np.cos(p[:, 0]), np.sin(p[:, 0] + p[:, 1])], axis=1)
    mag = rot.inv().apply(FIELD + anomaly)
    return np.concatenate([acc, speed * omega, mag], axis=1), _quat(rot)


@pytest.mark.parametrize("speed", [0.8, 1.0, 1.13, 1.25])
def test_time_warp_reads_what_the_faster_motion_reads(speed):
    t = np.arange(N) * DT
    x, q = _sensors(t)
    start, length = 300, 400
    out = warp_window(x, q, np.ones(N, bool), np.full(N, DT), start, length, speed, E_Z)
    t_new = t[start] / speed + np.arange(length) * DT  # sample k of the window is original time t_start + s k dt
    x_new, q_new = _sensors(t_new, speed)
    np.testing.assert_allclose(out["x"][:, 0:3], x_new[:, 0:3], atol=2e-5)  # specific force, g
    np.testing.assert_allclose(out["x"][:, 3:6], x_new[:, 3:6], atol=2e-5)  # rad/s
    np.testing.assert_allclose(out["x"][:, 6:9], x_new[:, 6:9], atol=2e-5)
    np.testing.assert_allclose(angle_error(out["q"], q_new), 0.0, atol=2e-5)  # slerp between 100 Hz samples
    assert out["mask"].all() and np.allclose(out["dt"], DT)


def test_time_warp_keeps_gravity_and_scales_rates():
    rot = Rotation.random(random_state=6)
    still = np.concatenate([np.tile(rot.inv().apply(E_Z), (N, 1)), np.zeros((N, 3)),
                            np.tile(rot.inv().apply(FIELD), (N, 1))], axis=1)
    out = warp_window(still, np.tile(_quat(rot), (N, 1)), np.ones(N, bool), np.full(N, DT), 10, 400, 1.2, E_Z)
    np.testing.assert_allclose(out["x"], still[10:410], atol=1e-12)  # at rest nothing changes: gravity is not scaled
    x = np.random.default_rng(6).normal(size=(N, 9))
    q = _quat(_orientation(np.arange(N) * DT))
    out = warp_window(x, q, np.ones(N, bool), np.full(N, DT), 0, 500, 2.0, E_Z)  # integer steps: no interpolation
    every_other = slice(0, 1000, 2)
    np.testing.assert_allclose(np.linalg.norm(out["x"][:, 3:6], axis=1),
                               2.0 * np.linalg.norm(x[every_other, 3:6], axis=1), rtol=1e-12)
    np.testing.assert_allclose(out["x"][:, 6:9], x[every_other, 6:9], atol=1e-12)
    gravity_part = _rot(q[every_other]).inv().apply(E_Z)  # s² a + (1 − s²) Rᵀ γ
    np.testing.assert_allclose(out["x"][:, 0:3], 4.0 * x[every_other, 0:3] - 3.0 * gravity_part, atol=1e-12)


def test_time_warp_at_speed_one_is_the_window():
    rng = np.random.default_rng(8)
    x, q = rng.normal(size=(600, 9)), _quat(Rotation.random(600, random_state=8))
    mask, dt = rng.random(600) > 0.2, np.full(600, DT)
    out = warp_window(x, q, mask, dt, 50, 300, 1.0, E_Z)
    np.testing.assert_allclose(out["x"], x[50:350], atol=1e-12)
    np.testing.assert_allclose(angle_error(out["q"], q[50:350]), 0.0, atol=1e-7)
    np.testing.assert_array_equal(out["mask"], mask[50:350])
    with pytest.raises(ValueError, match="runs past the end"):
        warp_window(x, q, mask, dt, 400, 300, 1.0, E_Z)


# ------------------------------------------------------------------- truth-gap filling
@pytest.mark.parametrize("lag", [0, 1])
def test_truth_gaps_are_bridged_by_the_gyro(lag):
    t = np.arange(N) * DT
    omega = np.stack([np.sin(0.9 * t), 2.0 * np.cos(0.4 * t), 0.5 + np.sin(1.7 * t)], axis=1)  # rad/s
    rate = omega[np.clip(np.arange(N - 1) + lag, 0, N - 1)]  # sample k+lag carries q_k to q_{k+1}
    truth = integrate_gyro(_quat(Rotation.random(random_state=9)), rate, DT)
    assert gyro_lag(truth, omega, t) == lag
    lost = truth.copy()
    for a, b in [(0, 40), (500, 800), (1200, 1201), (1900, N)]:  # both ends, a long gap, one sample
        lost[a:b] = np.nan
    filled = fill_truth_gaps(lost, omega, t)
    np.testing.assert_allclose(angle_error(filled, truth), 0.0, atol=1e-6)
    np.testing.assert_array_equal(fill_truth_gaps(np.full((5, 4), np.nan), omega[:5], t[:5]), np.full((5, 4), np.nan))


def test_site_field_is_the_mean_world_vector():
    rot = Rotation.random(400, random_state=10)
    e, gravity = _earth(np.random.default_rng(10)), np.array([0.0, 0.01, 1.002])
    x = np.concatenate([rot.inv().apply(gravity), np.zeros((400, 3)), rot.inv().apply(e)], axis=1)
    q = _quat(rot)
    q[:20] = np.nan  # unknown truth is left out
    site = SiteField.estimate([x], [q])
    np.testing.assert_allclose(site.earth_field, e, atol=1e-12)
    np.testing.assert_allclose(site.gravity, gravity, atol=1e-12)
    assert "inclination" in site.describe()


# ---------------------------------------------------------------------------- dataset
def _windows(rng: np.random.Generator, n: int = 900) -> tuple[WindowDataset, np.ndarray]:
    rot = _orientation(np.arange(n) * DT)
    x = np.concatenate([rot.inv().apply(E_Z), rng.normal(size=(n, 3)), rot.inv().apply(FIELD)], axis=1)
    mask = np.ones(n, bool)
    mask[100:130] = False
    truth = _quat(rot)
    q = np.where(mask[:, None], truth, [1.0, 0.0, 0.0, 0.0])
    arrays = {"x": [x.astype(np.float32)], "q": [q.astype(np.float32)], "mask": [mask],
              "dt": [np.full(n, DT, np.float32)]}
    return WindowDataset(arrays, window=200, stride=100), truth


def test_dataset_off_is_the_plain_windows_and_on_is_reproducible():
    windows, truth = _windows(np.random.default_rng(12))
    site = SiteField(gravity=E_Z, earth_field=FIELD)
    off = AugmentedWindowDataset(windows, [truth], site, AugmentationConfig(), seed=3)
    for i in range(len(windows)):
        for k, v in windows[i].items():
            torch.testing.assert_close(off[(i, 5)][k], v, rtol=0, atol=0)
    on = AugmentedWindowDataset(windows, [truth], site, AugmentationConfig(yaw=True, time_warp=(0.8, 1.25)), seed=3)
    a, b, c = on[(2, 0)], on[(2, 0)], on[(2, 1)]
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)  # (seed, epoch, index) alone
    assert not torch.equal(a["x"], c["x"])  # another epoch, another draw
    assert a["x"].shape == (200, 9) and a["q"].dtype == torch.float32 and a["mask"].dtype == torch.bool
    speeds = [on.draw(i, 0)[1] for i in range(200)]
    assert 0.8 <= min(speeds) < 0.85 and 1.2 < max(speeds) <= 1.25
    # every augmented window still sees the same Earth field and gravity in the world frame
    for i in range(len(windows)):
        item = on[(i, 7)]
        keep = item["mask"].numpy()
        rot = _rot(item["q"].double().numpy()[keep])
        np.testing.assert_allclose(rot.apply(item["x"].double().numpy()[keep, 6:9]), np.tile(FIELD, (keep.sum(), 1)), atol=1e-5)
        np.testing.assert_allclose(rot.apply(item["x"].double().numpy()[keep, 0:3]), np.tile(E_Z, (keep.sum(), 1)), atol=1e-5)


def test_sampler_tags_the_resumable_order_with_its_epoch():
    sampler, plain = AugmentationSampler(50, seed=4), ResumableRandomSampler(50, seed=4)
    for epoch in (0, 3):
        sampler.set_epoch(epoch), plain.set_epoch(epoch)
        assert list(sampler) == [(i, epoch) for i in plain]
    sampler.resume(3, 20)
    assert list(sampler) == [(i, 3) for i in plain.order(3)[20:]]


@pytest.mark.parametrize("value,message", [
    ({"yw": True}, "data.augmentation.yw: unknown key"),
    ({"yaw": "yes"}, "data.augmentation.yaw: expected"),
    ({"time_warp": [1.25, 0.8]}, "data.augmentation.time_warp: expected"),
    ({"time_warp": 1.1}, "data.augmentation.time_warp: expected"),
])
def test_bad_config_names_the_key(value, message):
    with pytest.raises(ConfigError, match=message):
        AugmentationConfig.from_dict(value)
    assert not AugmentationConfig.from_dict(None).enabled and not AugmentationConfig.from_dict({}).enabled


# ------------------------------------------------------------------------- DataModule
def _datamodule(root: Path, **kwargs):
    from idol_lightning.data.datamodule import OrientationDataModule

    dm = OrientationDataModule(root=str(root), buildings=[1], fit_splits=["train"], test_splits=["known"], seed=42,
                               window=200, stride=100, batch_size=8, **kwargs)
    dm.setup("fit")
    return dm


def test_only_training_windows_are_augmented(tiny_root):
    plain = _datamodule(tiny_root)
    aug = _datamodule(tiny_root, augmentation={"yaw": True, "time_warp": [0.8, 1.25]})
    assert type(plain.train_dataloader().sampler).__name__ == "RandomSampler"  # off: the loader as before
    loader = aug.train_dataloader()
    assert isinstance(loader.sampler, AugmentationSampler) and len(loader) == len(plain.train_dataloader())
    batch = next(iter(loader))
    assert batch["x"].shape == (8, 200, 9) and torch.isfinite(batch["x"]).all()
    again = next(iter(aug.train_dataloader()))
    torch.testing.assert_close(batch["x"], again["x"], rtol=0, atol=0)  # reproducible under the seed
    by_index = plain.train_set[loader.sampler.order(0)[0][0]]
    assert not torch.allclose(batch["x"][0], by_index["x"])
    for name in ("val_dataloader", "test_dataloader"):
        for a, b in zip(getattr(plain, name)(), getattr(aug, name)()):
            for k in ("x", "q", "mask", "dt"):
                torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)


def test_site_field_estimate_matches_the_simulated_earth_field(tiny_root):
    dm = _datamodule(tiny_root, augmentation={"yaw": True})
    dm.train_dataloader()
    meta = json.loads((tiny_root / "simulation.json").read_text())["buildings"]["building1"]
    truth = yaw_rotation(meta["yaw"]) @ np.array(meta["earth_field_uT"])  # building frame → world
    est = dm.site_field.earth_field
    angle = math.degrees(math.acos(truth @ est / np.linalg.norm(truth) / np.linalg.norm(est)))
    assert angle < 5.0, dm.site_field.describe()
    assert abs(dm.site_field.gravity[2] - 1.0) < 0.01


def test_stateful_sampling_refuses_augmentation(tiny_root):
    from idol_lightning.data.datamodule import OrientationDataModule

    with pytest.raises(ConfigError, match="data.augmentation needs data.sampling=random"):
        OrientationDataModule(root=str(tiny_root), sampling="stateful", augmentation={"yaw": True})


def test_the_broad_augmented_table_names_the_augmented_runs():
    conf = Path(CONFIG_DIR)
    methods = OmegaConf.to_container(OmegaConf.load(conf / "methods/orientation.yaml"), resolve=True)
    table = OmegaConf.to_container(OmegaConf.load(conf / "tables/broad_augmented.yaml"), resolve=True)
    assert set(table["methods"]) <= set(methods)
    for name in ("orientnet_augmented", "orientnet_ekf_chosen_augmented"):
        assert methods[name] == {**methods[name.replace("_augmented", "")], "runs": "orientnet_augmented"}


# ----------------------------------------------------------------------- train loops
def _train(overrides: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "WANDB_MODE": "disabled", "IDOL_ROOT": str(cwd), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "train.py"), "+debug=fast_dev_run", *overrides], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    return proc


def test_fast_dev_run_on_the_tiny_simulator_with_augmentation(tiny_root, tmp_path):
    out = tmp_path / "run"
    proc = _train([f"data.root={tiny_root}", "+data.augmentation.yaw=true", "+data.augmentation.time_warp=[0.8,1.25]",
                   f"hydra.run.dir={out}"], tmp_path)
    assert "orientation augmentation (yaw True, time warp (0.8, 1.25))" in proc.stdout + proc.stderr
    assert OmegaConf.load(out / "config.yaml").data.augmentation.yaw is True


@pytest.mark.skipif(not BROAD_ROOT.is_dir(), reason=f"BROAD data not available at {BROAD_ROOT} (set BROAD_ROOT)")
def test_fast_dev_run_of_the_broad_augmented_experiment(tmp_path):
    out = tmp_path / "run"
    proc = _train(["+experiment=orientnet_broad_augmented", f"data.root={BROAD_ROOT}", f"hydra.run.dir={out}"],
                  tmp_path)
    assert "orientation augmentation (yaw True, time warp (0.8, 1.25))" in proc.stdout + proc.stderr
    assert (out / "predictions").is_dir()
