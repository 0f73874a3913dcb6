"""Accelerometer saturation plateaus, found per axis and reported by ``idol-data validate`` (issue 22)."""
from __future__ import annotations

import io

import numpy as np
import pytest
from idol_fixture import idol_frame, write_frame, write_idol_root
from rich.console import Console

from idol_lightning.data.clipping import detect_clipping
from idol_lightning.data.dataset_summary import print_summary, summarize_root

G = 9.80665


def test_plateaus_are_found_per_axis_and_sign():
    t = np.arange(2000) / 100.0
    truth = np.column_stack([25.0 * np.sin(2 * np.pi * 2.0 * t), 3.0 * np.cos(t), np.full_like(t, G)])
    acc = truth.copy()
    acc[:, 0] = np.clip(truth[:, 0], -19.545, 19.553)  # asymmetric levels, as a calibrated sensor gives
    clipping = detect_clipping(acc)
    expected = (truth[:, 0] > 19.553) | (truth[:, 0] < -19.545)
    assert clipping.count == expected.sum() and np.array_equal(clipping.mask, expected)
    assert [axis for axis, _ in clipping.levels] == ["+x", "-x"]
    assert dict(clipping.levels)["+x"] == pytest.approx(19.553)
    assert "+x at 19.553 m/s²" in clipping.describe()


def test_no_saturation_where_the_signal_stays_in_range():
    rng = np.random.default_rng(0)
    still = np.round(np.array([0.0, 0.0, G]) + 0.01 * rng.standard_normal((3000, 3)), 2)  # quantized, repeats
    assert detect_clipping(still).count == 0
    peak = np.zeros((500, 3))
    peak[250, 1] = 30.0  # one spike, no plateau
    assert detect_clipping(peak).count == 0


def test_validate_reports_clipped_samples_and_files(tmp_path):
    root = write_idol_root(tmp_path / "root")
    path = root / "building1" / "train" / "0.feather"
    frame = idol_frame(n=300, seed=0)
    frame.loc[100:139, "iphoneAccY"] = -1.994  # g, CoreMotion sign: Android's +y at its ±2 g range
    write_frame(path, frame)
    summary = summarize_root(root)
    assert summary.ok
    assert [(source, n) for source, n, _, _ in summary.clipping] == [(str(path), 40)]
    out = io.StringIO()
    print_summary(summary, Console(file=out, width=250))
    text = out.getvalue()
    assert "accelerometer clipping: 40 samples in 1 file (" in text and f"{path}: 40 samples" in text
