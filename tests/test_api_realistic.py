"""The realistic phone API of the simulator (``data.simulate.api=realistic``;
idol_lightning/data/simulator/api_realistic.py, os_hard_iron.py, api_statistics.py): it composes and
simulates, ``vqf`` stays the default and unchanged, its error follows a field anomaly and recovers
after it, and the OS hard-iron estimate re-learns."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.idol_layout import API_ORIENT
from idol_lightning.data.simulator import SIMULATION_FILE, simulate_dataset
from idol_lightning.data.simulator.api_realistic import fusion_time_constants, realistic_api_orientation
from idol_lightning.data.simulator.api_statistics import piece_errors, simulated_pieces, summarize
from idol_lightning.data.simulator.os_hard_iron import online_hard_iron
from idol_lightning.geometry.quaternion import angle_error, from_rotvec, quat_conj, quat_rotate
from simulation_summary import mismatches, summarize as summarize_root

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TINY_SUMMARY = REPO / "tests" / "reference" / "tiny_simulation_summary.json"
RATE = 100.0
EARTH = np.array([0.0, 24.0, -44.0])  # µT, world (ENU): north and down, 50 µT at 61° dip
HARD_IRON = np.array([120.0, -80.0, 200.0])  # µT, device frame


@pytest.fixture(scope="module")
def realistic_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sim") / "tiny-api_realistic"
    simulate_dataset(root, preset="tiny", seed=0, api="realistic")
    return root


def test_realistic_changes_only_the_api_columns(realistic_root, tiny_root):
    found = mismatches(summarize_root(realistic_root), json.loads(DEFAULT_TINY_SUMMARY.read_text()))
    feathers = sorted(realistic_root.rglob("*.feather"))
    flagged = {line.split(" ")[1].rstrip(":") for line in found if ".feather" in line}
    assert flagged == set(API_ORIENT)  # every other column is the default's, within the tolerances
    description = json.loads((realistic_root / SIMULATION_FILE).read_text())
    assert description["api_model"] == "realistic"
    assert all("api_hard_iron_relearnt" in r for r in description["recordings"].values())
    for path in feathers:  # a unit quaternion per sample, different from the vqf API's
        q = pd.read_feather(path)[API_ORIENT].to_numpy()
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
        q_vqf = pd.read_feather(tiny_root / path.relative_to(realistic_root))[API_ORIENT].to_numpy()
        assert np.abs(q - q_vqf).max() > 1e-3


def test_vqf_is_the_default_and_unchanged(tmp_path, tiny_root):
    """``tiny_root`` is the default simulation; ``api="vqf"`` given explicitly writes the same files, and both
    match the reference measured before API models could be chosen."""
    explicit = tmp_path / "tiny-vqf"
    simulate_dataset(explicit, preset="tiny", seed=0, api="vqf")
    reference = json.loads(DEFAULT_TINY_SUMMARY.read_text())
    assert mismatches(summarize_root(explicit), reference) == []
    assert mismatches(summarize_root(tiny_root), reference) == []
    assert "api_model" not in json.loads((explicit / SIMULATION_FILE).read_text())


def test_a_bad_api_model_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="choose one of vqf, realistic"):
        simulate_dataset(tmp_path / "x", preset="tiny", seed=0, api="coremotion")


def test_config_names_the_root_after_its_api(tmp_path):
    from conftest import compose

    cfg = compose("train", [], tmp_path)
    assert cfg.data.simulate.api == "vqf" and cfg.data.root.endswith("/data/sim-mini-seed0")
    cfg = compose("train", ["data.simulate.api=realistic"], tmp_path)
    assert cfg.data.root.endswith("/data/sim-mini-seed0-api_realistic")


def test_api_statistics_score_the_simulated_pieces(realistic_root):
    pieces = simulated_pieces(realistic_root, piece_s=20.0)
    summary = summarize(pieces)
    assert summary["all"]["pieces"] == len(pieces) > 0
    assert sum(summary[k]["pieces"] for k in ("NoDist", "between", "Dist")) == len(pieces)
    q = from_rotvec(np.tile([0.1, -0.2, 0.3], (1500, 1)))
    assert np.allclose(piece_errors(q, q), 0.0, atol=1e-6)


def _still_phone(seconds: float, anomaly: tuple[float, float], anomaly_deg: float):
    """A phone lying still (device = world), noise-free, in ``EARTH`` turned by ``anomaly_deg`` about the
    vertical during ``anomaly`` (s): gyr, acc, raw mag ``(N, 3)`` and the anomaly mask."""
    n = int(seconds * RATE)
    t = np.arange(n) / RATE
    inside = (t >= anomaly[0]) & (t < anomaly[1])
    turned = quat_rotate(from_rotvec(np.array([0.0, 0.0, np.radians(anomaly_deg)])), EARTH)
    field = np.where(inside[:, None], turned, EARTH)
    return np.zeros((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)), field + HARD_IRON, inside


def test_realistic_error_follows_a_field_anomaly_and_recovers():
    """A 30° heading anomaly for 20 s: the realistic API (no disturbance rejection, ≈ 2 s heading time
    constant) follows it within seconds and recovers after it."""
    gyr, acc, mag, inside = _still_phone(80.0, (20.0, 40.0), 30.0)
    truth = np.tile([1.0, 0.0, 0.0, 0.0], (len(gyr), 1))
    q_real, hard_iron = realistic_api_orientation(gyr, acc, mag, HARD_IRON, 0.0, dt=1.0 / RATE)
    assert np.allclose(hard_iron, HARD_IRON)  # a still phone gives no batch with spread: nothing re-learnt
    err_real = np.degrees(angle_error(q_real, truth))
    t = np.arange(len(gyr)) / RATE
    before, late_inside, after = (t > 10) & (t < 20), (t > 30) & (t < 40), t > 60
    assert err_real[before].max() < 1.0
    assert err_real[late_inside].mean() > 25.0  # follows the disturbed field
    assert err_real[(t > 22.0) & (t < 23.0)].mean() > 15.0  # half of it within about 2 s
    assert err_real[after].max() < 2.0  # recovers once the field is the Earth's again
    assert fusion_time_constants()[1] == pytest.approx(1.86, abs=0.05)


def _tumbling_readings(seconds: float, rng: np.random.Generator) -> np.ndarray:
    """Raw readings (µT) of a phone turning smoothly through all orientations (a rotation vector wandering
    within ±π per axis) in ``EARTH`` with ``HARD_IRON``."""
    n = int(seconds * RATE)
    t = np.arange(n) / RATE
    rotvec = np.pi * np.sin(2.0 * np.pi * t[:, None] * np.array([0.11, 0.17, 0.23]) + rng.uniform(0, 6.3, 3))
    q = from_rotvec(rotvec)
    return quat_rotate(quat_conj(q), np.broadcast_to(EARTH, (n, 3))) + HARD_IRON + rng.normal(0.0, 0.3, (n, 3))


def test_the_os_hard_iron_estimate_converges_from_a_wrong_start_and_relearns():
    rng = np.random.default_rng(0)
    mag = _tumbling_readings(60.0, rng)
    start = HARD_IRON + np.array([30.0, -20.0, 25.0])
    estimate, changes = online_hard_iron(mag, start, rate=RATE)
    assert np.allclose(estimate[0], start) and len(changes) > 0
    assert np.linalg.norm(estimate[-1] - HARD_IRON) < 2.0  # converged from 45 µT off
    # a strong uniform offset field (a magnet nearby) for 9 s corrupts it; the tumbling after re-learns it
    corrupted = mag.copy()
    corrupted[int(21 * RATE):int(30 * RATE)] += np.array([25.0, 0.0, 0.0])
    estimate, _ = online_hard_iron(corrupted, HARD_IRON, rate=RATE)
    assert np.linalg.norm(estimate[int(31 * RATE)] - HARD_IRON) > 15.0  # accepted the disturbed batches
    assert np.linalg.norm(estimate[-1] - HARD_IRON) < 2.0
