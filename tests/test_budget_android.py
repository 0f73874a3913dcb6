"""The ``budget_android`` phones and the ``tyrex_room`` site field of the simulator (issue 22): the
model's ranges are the documented data-sheet and measured figures, it composes and simulates on
``tiny`` with ±2 g clipping and a 50 Hz magnetometer, the site field is drawn in its range, and the
default site draws what it always drew."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from idol_lightning.data.idol_layout import PHONE_ACC, PHONE_MAG, STANDARD_GRAVITY
from idol_lightning.data.simulator import SIMULATION_FILE, simulate_dataset
from idol_lightning.data.simulator.buildings import SITE_FIELDS, check_site, earth_field
from idol_lightning.data.simulator.phones import BUDGET_ANDROID, NEXUS5_ACC_CLIP, draw_phone, make_phones
from idol_lightning.data.simulator.sensors import resampled_from


@pytest.fixture(scope="module")
def budget_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sim") / "tiny-budget"
    simulate_dataset(root, preset="tiny", seed=0, phones="budget_android", site="tyrex_room")
    return root


def _field_and_inclination(b: np.ndarray) -> tuple[float, float]:
    magnitude = float(np.linalg.norm(b))
    return magnitude, float(np.degrees(np.arcsin(-b[2] / magnitude)))


def test_the_model_holds_the_documented_ranges():
    """docs/data.md ("Phones") and the BUDGET_ANDROID comment: MPU-6515 ZRO ±5 °/s and zero-g ±60 mg as
    2σ, sensitivity ±3 % as 2σ, ±2 g clipping at the Nexus 5's plateau, AK8963 at 50 Hz, |h| 200–600 µT."""
    m = BUDGET_ANDROID
    assert m.gyro_bias == pytest.approx(np.deg2rad(5.0) / 2, rel=0.1)
    assert m.acc_bias == pytest.approx(0.060 * STANDARD_GRAVITY / 2, rel=0.1)
    assert m.gyro_scale == m.acc_scale == pytest.approx(0.015)
    assert m.acc_range == NEXUS5_ACC_CLIP == pytest.approx(1.994 * STANDARD_GRAVITY, abs=0.01)
    assert m.mag_rate == 50.0 and m.hard_iron == 400.0
    # The Nexus 5 of the Tyrex recordings (its README): z gyro offset 0.07 rad/s within 2σ, |h| ≈ 420 µT in range.
    assert 0.07 < 2 * m.gyro_bias and 0.5 * m.hard_iron <= 420.0 <= 1.5 * m.hard_iron
    magnitudes = [np.linalg.norm(draw_phone(m, np.random.default_rng(i)).magnetometer.hard_iron) for i in range(200)]
    assert 200.0 <= min(magnitudes) and max(magnitudes) <= 600.0 and max(magnitudes) > 550.0


def test_every_subject_carries_its_own_unit():
    phones = make_phones(0, "budget_android")
    assert {p.model for p in phones} == {BUDGET_ANDROID.name}
    hard = np.array([p.magnetometer.hard_iron for p in phones])
    assert len(np.unique(hard.round(6), axis=0)) == len(phones)
    assert make_phones(0, "budget_android")[1].to_dict() == phones[1].to_dict()


def test_resampling_keeps_every_other_sample_and_interpolates_between():
    x = np.random.default_rng(0).normal(size=(11, 3))
    y = resampled_from(x, 50.0)
    np.testing.assert_allclose(y[::2], x[::2])
    np.testing.assert_allclose(y[1:-1:2], 0.5 * (x[0:-2:2] + x[2::2]))
    assert resampled_from(x, 100.0) is x
    with pytest.raises(ValueError, match="must divide"):
        resampled_from(x, 30.0)


def test_it_simulates_on_tiny_with_clipping_and_a_50_hz_magnetometer(budget_root):
    description = json.loads((budget_root / SIMULATION_FILE).read_text())
    assert description["phones"] == "budget_android" and description["site"] == "tyrex_room"
    record = next(iter(description["recordings"].values()))
    assert record["phone"]["model"] == BUDGET_ANDROID.name
    assert record["phone"]["acc_range_m_s2"] == NEXUS5_ACC_CLIP and record["phone"]["mag_rate_hz"] == 50.0
    clipped = 0
    for path in sorted(budget_root.rglob("*.feather")):
        frame = pd.read_feather(path)
        acc = frame[PHONE_ACC].to_numpy() * STANDARD_GRAVITY
        assert np.abs(acc).max() <= NEXUS5_ACC_CLIP * (1 + 1e-6)
        clipped += int(np.count_nonzero(np.isclose(np.abs(acc), NEXUS5_ACC_CLIP)))
        mag = frame[PHONE_MAG].to_numpy()
        np.testing.assert_allclose(mag[1:-1:2], 0.5 * (mag[0:-2:2] + mag[2::2]), atol=1e-6)
    assert clipped > 0  # the simulated motion reaches ±2 g somewhere
    for building in description["buildings"].values():
        magnitude, inclination = _field_and_inclination(np.array(building["earth_field_uT"]))
        assert 40.0 <= magnitude <= 45.0 and 55.0 <= inclination <= 61.0


def test_the_site_field_is_drawn_in_its_range_and_the_default_is_unchanged():
    for site, ((f_lo, f_hi), (i_lo, i_hi)) in SITE_FIELDS.items():
        for seed in range(50):
            magnitude, inclination = _field_and_inclination(earth_field(np.random.default_rng(seed), site))
            assert f_lo - 1e-9 <= magnitude <= f_hi + 1e-9 and i_lo - 1e-9 <= inclination <= i_hi + 1e-9
    # default: the formula the simulator used before sites could be chosen, on the same three draws.
    rng = np.random.default_rng(7)
    f, i, north = rng.uniform(48.0, 52.0), np.deg2rad(rng.uniform(58.0, 64.0)), rng.uniform(-np.pi, np.pi)
    before = np.array([f * np.cos(i) * np.cos(north), f * np.cos(i) * np.sin(north), -f * np.sin(i)])
    np.testing.assert_allclose(earth_field(np.random.default_rng(7)), before, rtol=1e-12)
    with pytest.raises(ValueError, match="site='moon'.*default, tyrex_room"):
        check_site("moon")


def test_config_names_the_root_after_its_phones_and_site(tmp_path):
    from conftest import compose

    cfg = compose("train", ["data.simulate.phones=budget_android", "data.simulate.site=tyrex_room"], tmp_path)
    assert cfg.data.root.endswith("/data/sim-mini-seed0-phones_budget_android-site_tyrex_room")
    assert compose("train", [], tmp_path).data.root.endswith("/data/sim-mini-seed0")
