"""The wiggle measurement (metrics.wiggle, evaluation.wiggle) on synthetic walks with a known sway."""
from __future__ import annotations

import numpy as np
import pytest

from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.evaluation.wiggle import GROUND_TRUTH, trajectory_wiggle
from idol_lightning.metrics.wiggle import band_amplitude, path_offsets, step_frequency, walking_mask, welch_psd

RATE = 100.0
STRIDE_HZ = 0.85


def _walk(sway: float, seconds: float = 120.0, speed: float = 1.2, seed: int = 0):
    """A walk along an L (a 90° turn half-way) with a lateral ``sway`` (m) at the stride frequency and
    a 2-cm bounce at the step frequency; returns ``t (N,)``, ``p (N, 3)`` m and the left normal ``(N, 2)``."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE)) / RATE
    heading = 0.5 * np.pi / (1.0 + np.exp(-(t - seconds / 2) / 1.5))  # a smooth turn
    u = np.column_stack([np.cos(heading), np.sin(heading)])
    body = np.cumsum(speed * u / RATE, axis=0)
    left = np.column_stack([-u[:, 1], u[:, 0]])
    phase = 2 * np.pi * STRIDE_HZ * t + rng.uniform(0, 2 * np.pi)
    xy = body + (sway * np.sin(phase))[:, None] * left
    z = 1.1 + 0.02 * np.cos(2 * phase)
    return t, np.column_stack([xy, z]), left, phase


def test_a_known_sway_is_measured_at_its_amplitude_and_frequency():
    t, p, _, _ = _walk(sway=0.03)
    off = path_offsets(p, RATE)
    walking = walking_mask(off.speed)
    assert walking[200:-200].all()
    assert step_frequency(p[:, 2], walking, RATE) == pytest.approx(2 * STRIDE_HZ, abs=0.1)
    f, psd, count = welch_psd(off.lateral, walking, RATE)
    assert count > 10
    assert band_amplitude(f, psd, (0.68, 1.02)) == pytest.approx(0.03, rel=0.1)
    assert band_amplitude(f, psd, (1.36, 2.04)) < 0.003  # nothing sideways at the step frequency
    assert band_amplitude(f, psd, (0.1, 0.3)) < 0.01  # the turn stays in the course (a few mm cut corner)


def test_a_wiggling_estimate_shows_its_own_amplitude_and_its_error():
    t, p, left, phase = _walk(sway=0.03)
    meta = TrajectoryMeta(name="b/known/0", dataset="sim", source=None)
    traj = Trajectory(t=t, acc=np.zeros((len(t), 3)), gyr=np.zeros((len(t), 3)), mag=np.zeros((len(t), 3)),
                      meta=meta, p_gt=p)
    wiggle = 0.30 * np.sin(phase)[:, None] * left  # ten times the sway, in phase: 27 cm of error
    out = trajectory_wiggle(traj, {"est": p[:, :2] + wiggle, "smooth": p[:, :2] - 0.03 * np.sin(phase)[:, None] * left})
    assert out[GROUND_TRUTH]["lateral_stride"] == pytest.approx(0.03, rel=0.1)
    assert out[GROUND_TRUTH]["error_lateral_stride"] == 0
    assert out["est"]["lateral_stride"] == pytest.approx(0.33, rel=0.1)
    assert out["est"]["error_lateral_stride"] == pytest.approx(0.30, rel=0.1)
    assert out["smooth"]["lateral_stride"] < 0.003  # a path without the sway: its error is the sway
    assert out["smooth"]["error_lateral_stride"] == pytest.approx(0.03, rel=0.1)
    assert out["est"]["stride_hz"] == pytest.approx(STRIDE_HZ, abs=0.05)
    assert out["est"]["gain_stride"] == pytest.approx(11.0, rel=0.05)  # (0.03 + 0.30) / 0.03, in phase
    assert abs(out["est"]["phase_stride_deg"]) < 5
    assert out[GROUND_TRUTH]["gain_stride"] == pytest.approx(1.0, rel=1e-6)


def test_non_finite_paths_are_refused():
    _, p, _, _ = _walk(sway=0.0, seconds=20.0)
    p[5, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        path_offsets(p, RATE)


def test_the_cli_refuses_bad_arguments_with_one_line(tmp_path, capsys):
    from idol_lightning.cli.wiggle import main

    assert main(["--data", str(tmp_path), "--building", "1", "--pred", f"idol={tmp_path / 'none'}"]) == 2
    assert main(["--data", str(tmp_path), "--building", "1", "--pred", "idol"]) == 2
    assert main(["--data", str(tmp_path), "--building", "1", "--ckpt", f"idol={tmp_path}/x.ckpt"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 3 and all(line.startswith("wiggle: ") for line in lines)
