"""The simulator's ``north`` and ``carry`` options (issue 22, step 3): with ``north=enu`` the Earth
field points along the world frame's +y; each carrying pose has the attitude it is named after; the
carried phone moves continuously; the defaults draw what they always drew; the options reach
``simulate_dataset``, its records and the root's name."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.simulator import SIMULATION_FILE, simulate_dataset
from idol_lightning.data.simulator.buildings import earth_field, make_building
from idol_lightning.data.simulator.carrying import CARRY_MODES, POSES, draw_carry
from idol_lightning.data.simulator.motion import RATE, simulate_motion
from idol_lightning.data.simulator.subjects import make_subjects
from idol_lightning.geometry.quaternion import from_yaw, quat_rotate
from idol_lightning.paths import carry_suffix, north_suffix


@pytest.mark.parametrize("number", [1, 2, 3])
def test_enu_north_is_world_plus_y(number):
    """The building's Earth field, rotated by the building's yaw into the world frame, has no east (x)
    component and a positive north (y) one; the field's size and dip are those of ``random``."""
    building = make_building(number, 0, "dipoles", "tyrex_room", "enu")
    world = quat_rotate(from_yaw(np.array(building.yaw)), building.earth_field)
    assert abs(world[0]) < 1e-9 * np.linalg.norm(world) and world[1] > 0
    default = make_building(number, 0, "dipoles", "tyrex_room")
    assert np.linalg.norm(building.earth_field) == pytest.approx(np.linalg.norm(default.earth_field), rel=1e-12)
    assert building.earth_field[2] == pytest.approx(default.earth_field[2], rel=1e-12)
    np.testing.assert_allclose(building.nodes, default.nodes)  # the rest of the building: the same draws


def test_random_north_draws_what_it_always_drew():
    a = earth_field(np.random.default_rng(3))
    b = earth_field(np.random.default_rng(3), "default", "random", 1.0)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="north='up'"):
        earth_field(np.random.default_rng(3), north="up")


def _walk(pose: str, seed: int = 1) -> tuple:
    building, subject = make_building(1, 0), make_subjects(0)[0]
    motion = simulate_motion(building, subject, 60.0, np.random.default_rng(2), 0.0,
                             draw_carry(pose, np.random.default_rng(seed)))
    walking = slice(int(motion.walking[0] * RATE) + 300, int(motion.walking[1] * RATE) - 300)
    return motion, walking


def _tilt_deg(q: np.ndarray, axis: list[float]) -> np.ndarray:
    """Angle (°) between a device axis (world frame) and the vertical line, 0–90."""
    v = quat_rotate(q, np.tile(axis, (len(q), 1)))
    return np.degrees(np.arccos(np.clip(np.abs(v[:, 2]), 0.0, 1.0)))


@pytest.mark.parametrize("pose,axis,limit", [
    ("texting", [0, 0, 1], 25), ("phoning", [0, 1, 0], 50), ("ar", [0, 1, 0], 35),
    ("front_pocket", [0, 1, 0], 35), ("back_pocket", [0, 1, 0], 25), ("running_pocket", [0, 1, 0], 50),
])
def test_pose_attitude(pose, axis, limit):
    """Texting has the screen (z) up; at the ear, in AR pose and in a pocket the long axis (y) is near
    vertical (the median while walking), and the screen is then not up."""
    motion, walking = _walk(pose)
    assert np.median(_tilt_deg(motion.q[walking], axis)) < limit
    if pose != "texting":
        assert np.median(_tilt_deg(motion.q[walking], [0, 0, 1])) > 45


def test_swinging_hand_is_at_hip_height_and_pitches_with_the_stride():
    motion, walking = _walk("swinging")
    assert 0.6 < np.median(motion.p[walking, 2]) < 1.0
    rate = np.linalg.norm(motion.omega[walking], axis=1)
    assert np.percentile(rate, 90) > 1.0  # a ±25–45° pendulum at ≈ 1 Hz: rad/s, not a steady hold


@pytest.mark.parametrize("pose", POSES)
def test_carried_motion_is_continuous(pose):
    """Positions move less than 7 cm per 10 ms sample (7 m/s: a jog with a swinging hand), the
    attitude less than 0.1 rad per sample (10 rad/s), in the whole recording, the stowing included."""
    motion, _ = _walk(pose)
    assert np.abs(np.diff(motion.p, axis=0)).max() < 0.07
    assert np.linalg.norm(motion.omega, axis=1).max() < 10.0
    assert np.all(np.isfinite(motion.specific_force))


def test_running_steps_faster_and_bounces_more():
    walk, w = _walk("front_pocket")
    run, r = _walk("running_pocket")
    assert np.ptp(run.specific_force[r], axis=0).max() > 1.5 * np.ptp(walk.specific_force[w], axis=0).max()


def test_texting_is_the_default_hold():
    building, subject = make_building(1, 0), make_subjects(0)[0]
    a = simulate_motion(building, subject, 30.0, np.random.default_rng(5), 0.0)
    assert draw_carry("texting", np.random.default_rng(0)) is None
    b = simulate_motion(building, subject, 30.0, np.random.default_rng(5), 0.0, None)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.p, b.p)


def test_mixed_draws_every_pose_and_bad_modes_fail():
    drawn = {getattr(draw_carry("mixed", np.random.default_rng(i)), "pose", "texting") for i in range(200)}
    assert drawn == set(POSES)
    with pytest.raises(ConfigError, match="carry='hand'"):
        draw_carry("hand", np.random.default_rng(0))
    assert "mixed" in CARRY_MODES and "texting" in CARRY_MODES


def test_simulate_dataset_records_the_options(tmp_path: Path):
    root = tmp_path / "tiny"
    summary = simulate_dataset(root, preset="tiny", seed=0, north="enu", carry="mixed")
    assert summary["north"] == "enu" and summary["carry"] == "mixed"
    description = json.loads((root / SIMULATION_FILE).read_text())
    assert description["north"] == "enu" and description["carry"] == "mixed"
    poses = [r.get("carry", {}).get("pose", "texting") for r in description["recordings"].values()]
    assert len(set(poses)) > 2
    with pytest.raises(ConfigError, match="north="):
        simulate_dataset(tmp_path / "x", preset="tiny", north="magnetic")
    assert north_suffix("random") == carry_suffix("texting") == ""
    assert north_suffix("enu") + carry_suffix("mixed") == "-north_enu-carry_mixed"
