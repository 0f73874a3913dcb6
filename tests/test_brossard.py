"""Brossard et al. (RA-L 2020) gyro denoiser: causality, integration, increment loss, learning a bias."""
from __future__ import annotations

from functools import partial
from pathlib import Path

import hydra
import lightning as L
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from torch.utils.data import DataLoader, Dataset

from idol_lightning.methods.orientation.brossard import brossard
from idol_lightning.filters.gyro import gyro_integration
from idol_lightning.callbacks.prediction_writer import PredictionWriter
from idol_lightning.data.idol_layout import STANDARD_GRAVITY
from idol_lightning.evaluation.predictions import read_prediction
from idol_lightning.geometry import quat_conj, quat_rotate
from idol_lightning.metrics import orientation_rmse
from idol_lightning.models.gyro_denoiser import GyroDenoiser
from idol_lightning.modules.gyro_denoising_module import GyroDenoisingModule, increment_loss, integrate_from_truth

CONF = str(Path(__file__).resolve().parents[1] / "conf")
RATE = 100.0
DT = 1.0 / RATE
Q0 = np.array([0.9, 0.1, -0.3, 0.3]) / np.linalg.norm([0.9, 0.1, -0.3, 0.3])


def motion(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True body rate ``ω (n,3)`` rad/s (smooth sinusoids), orientation ``q (n,4)``, specific force (m/s²)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    freq, amp, phase = rng.uniform(0.1, 1.5, (4, 3)), rng.uniform(0.2, 0.8, (4, 3)), rng.uniform(0, 6.3, (4, 3))
    omega = (amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)).sum(axis=1)
    q = gyro_integration(omega, Q0, DT)
    acc = quat_rotate(quat_conj(q), np.array([0.0, 0.0, STANDARD_GRAVITY]))
    return omega, q, acc


def small_net(**kwargs) -> GyroDenoiser:
    torch.manual_seed(0)
    return GyroDenoiser(channels=(8, 8, 8, 8), **kwargs)


def test_net_is_causal():
    net = small_net()
    torch.nn.init.normal_(net.head.weight)  # a non-zero correction, so that the test can fail
    net.eval()
    x = torch.randn(2, 300, 6)
    changed = x.clone()
    changed[:, 200:] += torch.randn(2, 100, 6)
    with torch.no_grad():
        y, y_changed = net(x), net(changed)
    assert torch.equal(y[:, :200], y_changed[:, :200])
    assert (y[:, 200:] - y_changed[:, 200:]).abs().amax() > 1e-3
    assert net.receptive_field == 1 + 6 * (1 + 4 + 16 + 64)


def test_zero_correction_and_identity_calibration_is_gyro_integration():
    omega, _, acc = motion(1000, seed=1)
    net = small_net()
    net.fit_normalisation(torch.randn(100, 6) * 3 + 1)  # any normalisation: the correction stays zero
    gyr = omega + 0.01
    imu = torch.as_tensor(np.concatenate([acc / STANDARD_GRAVITY, gyr], 1), dtype=torch.float32)[None]
    assert torch.count_nonzero(net.correction(imu)) == 0
    expected = gyro_integration(gyr, Q0, DT)
    assert np.abs(brossard(net, acc, gyr, RATE, Q0) - expected).max() < 1e-6
    with torch.no_grad():
        net.calibration_offset.copy_(torch.tensor([[0.02, -0.01, 0.0], [0.01, -0.03, 0.02], [0.0, 0.01, 0.01]]))
    calibrated = gyr @ net.calibration.detach().double().numpy().T
    assert np.abs(brossard(net, acc, gyr, RATE, Q0) - gyro_integration(calibrated, Q0, DT)).max() < 1e-6
    assert np.abs(brossard(net, acc, gyr, RATE, Q0) - expected).max() > 1e-3


def test_brossard_rejects_bad_input():
    omega, _, acc = motion(100, seed=1)
    with pytest.raises(ValueError, match="brossard: 'gyr'"):
        brossard(small_net(), acc, omega[:, :2], RATE, Q0)
    with pytest.raises(ValueError, match="brossard: 'q0'"):
        brossard(small_net(), acc, omega, RATE, np.zeros(4))


def _loss(gyr, q, mask=None):
    gyr, q = torch.as_tensor(gyr)[None], torch.as_tensor(q)[None]
    mask = torch.ones(gyr.shape[:2], dtype=torch.bool) if mask is None else torch.as_tensor(mask)[None]
    return increment_loss(gyr, q, mask, DT, steps=16).item()


def test_increment_loss_is_zero_for_the_true_gyro_and_grows_with_bias():
    omega, q, _ = motion(800, seed=2)
    assert _loss(omega, q) < 1e-9  # also pins the convention: ω_k covers t_{k−1} → t_k
    losses = [_loss(omega + b, q) for b in (0.002, 0.01, 0.05, 0.2)]
    assert 0 < losses[0] and all(a < b for a, b in zip(losses, losses[1:]))


@pytest.mark.parametrize("bias", [0.01, 1.0])
def test_increment_loss_value_on_a_static_device(bias):
    """At rest with a bias ``b`` on x, every increment errs by ``b·j·dt`` on one axis."""
    q = np.tile(Q0, (200, 1))
    gyr = np.zeros((200, 3))
    gyr[:, 0] = bias
    d = 0.005

    def huber(e):
        return 0.5 * e**2 if e < d else d * (e - 0.5 * d)

    expected = (huber(bias * 16 * DT) + 0.5 * huber(bias * 32 * DT)) / 3 / d**2
    assert _loss(gyr, q) == pytest.approx(expected, rel=1e-6)


def test_increment_loss_skips_masked_steps():
    omega, q, _ = motion(400, seed=3)
    corrupted = omega.copy()
    corrupted[150:170] += 5.0
    mask = np.ones(400, dtype=bool)
    mask[160] = False
    assert _loss(corrupted, q) > 0.5
    assert _loss(corrupted, q, mask) > 0.5  # steps 150..159 and 161..169 still corrupt valid increments
    mask[150:170] = False
    assert _loss(corrupted, q, mask) < 1e-9
    with pytest.raises(ValueError, match="power of two"):
        increment_loss(torch.zeros(1, 100, 3), torch.zeros(1, 100, 4), torch.ones(1, 100, dtype=torch.bool), DT, 12)


def test_open_loop_starts_at_the_first_valid_ground_truth_step():
    omega, q, _ = motion(300, seed=6)
    mask = np.ones(300, dtype=bool)
    mask[:5] = False
    out = integrate_from_truth(torch.as_tensor(omega), torch.as_tensor(q), torch.as_tensor(mask),
                               torch.full((300,), DT, dtype=torch.float64)).numpy()
    assert np.abs(out[:6] - q[5]).max() < 1e-12
    assert np.abs(out[5:] - gyro_integration(omega[5:], q[5], DT)).max() < 1e-9


class _Windows(Dataset):
    def __init__(self, x: np.ndarray, q: np.ndarray, window: int, n: int, seed: int) -> None:
        self.x, self.q = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(q, dtype=torch.float32)
        self.window = window
        self.starts = np.random.default_rng(seed).integers(0, len(x) - window, n)

    def __len__(self) -> int:
        return len(self.starts)

    def __getitem__(self, i: int) -> dict:
        s = slice(self.starts[i], self.starts[i] + self.window)
        return {"x": self.x[s], "q": self.q[s], "mask": torch.ones(self.window, dtype=torch.bool)}


def _features(acc, gyr) -> np.ndarray:
    return np.concatenate([acc / STANDARD_GRAVITY, gyr, np.zeros_like(acc)], axis=1)  # mag unused


@pytest.fixture
def one_thread():
    """Intra-op threads off: on a shared 2-core machine they slow small convolutions down many-fold."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_module_learns_a_constant_gyro_bias_and_writes_predictions(tmp_path, one_thread):
    bias = np.array([0.02, -0.015, 0.01])
    rng = np.random.default_rng(0)
    omega, q, acc = motion(6000, seed=4)
    gyr = omega + bias + 0.002 * rng.standard_normal(omega.shape)
    train = DataLoader(_Windows(_features(acc, gyr), q, window=128, n=16 * 300, seed=0), batch_size=16)
    omega_v, q_v, acc_v = motion(3000, seed=5)  # a held-out motion with the same sensor
    gyr_v = omega_v + bias + 0.002 * rng.standard_normal(omega_v.shape)
    val_item = {"x": torch.as_tensor(_features(acc_v, gyr_v), dtype=torch.float32)[None],
                "q": torch.as_tensor(q_v, dtype=torch.float32)[None], "mask": torch.ones(1, 3000, dtype=torch.bool),
                "t": torch.arange(3000, dtype=torch.float64)[None] * DT, "name": ["synthetic/val"]}
    val = DataLoader([val_item], batch_size=None)

    L.seed_everything(0)
    net = small_net(dilations=(1, 2, 4, 8), dropout=0.0)  # a short receptive field keeps the test fast
    module = GyroDenoisingModule(net, optimizer=partial(torch.optim.AdamW, lr=1e-2))
    trainer = L.Trainer(max_epochs=1, accelerator="cpu", logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, num_sanity_val_steps=0)
    trainer.fit(module, train, val)
    assert bool(module.net.normalisation_fitted)
    assert np.abs(module.net.input_mean[3:].numpy() - gyr.mean(0)).max() < 0.05
    assert np.abs(module.net.input_std[3:].numpy() / gyr.std(0) - 1).max() < 0.1

    raw = float(orientation_rmse(q_v, gyro_integration(gyr_v, q_v[0], DT)))
    learned = float(trainer.callback_metrics["val/orient_rmse"])
    estimate = brossard(module, acc_v, gyr_v, RATE, q_v[0])
    assert float(orientation_rmse(q_v, estimate)) == pytest.approx(learned, rel=1e-3)
    print(f"orientation RMSE over 30 s: raw gyro {raw:.4f} rad, denoised {learned:.4f} rad")
    assert learned < 0.1 * raw

    trainer.save_checkpoint(tmp_path / "model.ckpt")
    restored = GyroDenoisingModule.load_from_checkpoint(tmp_path / "model.ckpt", weights_only=False)
    assert bool(restored.net.normalisation_fitted)
    assert np.abs(brossard(restored, acc_v, gyr_v, RATE, q_v[0]) - estimate).max() < 1e-9

    trainer = L.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False, enable_model_summary=False,
                        callbacks=[PredictionWriter(str(tmp_path))])
    trainer.test(module, val)
    written = read_prediction(tmp_path / "synthetic" / "val.feather")
    assert np.allclose(written.t, val_item["t"][0].numpy())
    assert np.abs(written.q - estimate).max() < 1e-5


def test_hydra_config_composes_and_instantiates():
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        cfg = compose(config_name="train", overrides=["model=gyro_denoiser", "task=gyro_denoising"])
    module = hydra.utils.instantiate(cfg.task)
    assert isinstance(module, GyroDenoisingModule) and isinstance(module.net, GyroDenoiser)
    assert module.net.receptive_field == 511 and module.hparams.increment_steps == 16
    assert isinstance(module.configure_optimizers(), torch.optim.AdamW)
