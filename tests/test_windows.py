"""Training windows are views with the right bounds."""
from __future__ import annotations

import numpy as np
import pytest

from idol_lightning.data.windows import WindowDataset


def test_windows_cover_trajectories_without_copying():
    a = np.arange(10 * 3, dtype=np.float32).reshape(10, 3)
    b = np.arange(7 * 3, dtype=np.float32).reshape(7, 3)
    ds = WindowDataset({"x": [a, b]}, window=4, stride=3)
    assert len(ds) == 3 + 2  # starts 0,3,6 in a; 0,3 in b
    item = ds[1]["x"]
    assert np.array_equal(item.numpy(), a[3:7])
    assert np.shares_memory(item.numpy(), ds.arrays["x"][0])


def test_short_trajectories_are_skipped_and_window_can_grow():
    ds = WindowDataset({"x": [np.zeros((5, 1), np.float32), np.zeros((50, 1), np.float32)]}, window=10, stride=10)
    assert len(ds) == 5
    ds.set_window(40)
    assert len(ds) == 2 and ds[0]["x"].shape == (40, 1)


def test_mismatched_arrays_fail():
    with pytest.raises(ValueError, match="lengths"):
        WindowDataset({"x": [np.zeros((5, 1))], "q": [np.zeros((6, 4))]}, window=2, stride=1)
