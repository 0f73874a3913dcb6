"""``metrics.orientation.tilt_errors``: the angle between estimated and true vertical in the device
frame, blind to heading, against hand-computed cases."""
from __future__ import annotations

import numpy as np
import pytest

from idol_lightning.geometry.quaternion import from_rotvec, quat_mul
from idol_lightning.metrics.orientation import tilt_errors


def test_tilt_error_ignores_heading_and_measures_tilt():
    q_gt = from_rotvec(np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    q_est = from_rotvec(np.array([[0.0, 0.0, 2.5], [0.2, 0.0, 0.0], [0.0, 0.3, 0.0]]))
    q_est[1] = -q_est[1]  # the sign of a quaternion plays no part
    np.testing.assert_allclose(tilt_errors(q_est, q_gt), [0.0, 0.0, 0.3], atol=1e-7)
    # a heading error on top of a tilted truth leaves the tilt error at zero
    yawed = from_rotvec(np.array([[0.0, 0.0, 1.0]]))
    assert tilt_errors(quat_mul(yawed, q_gt[1:2]), q_gt[1:2])[0] == pytest.approx(0.0, abs=1e-7)
