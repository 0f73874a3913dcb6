"""IDOL's position module: window chaining, world-frame features, orientation sources, the loss, the loop."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from idol_lightning.data.features import world_frame_inputs
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.geometry import from_yaw, quat_conj, quat_mul, quat_rotate
from idol_lightning.models.position_net import PositionNet, chain_windows, window_starts
from idol_lightning.config_schema import ConfigError
from idol_lightning.modules.position_module import (
    PositionModule,
    masked_local_mse,
    masked_window_mse,
    trajectory_positions,
)
from idol_lightning.methods.orientation.sources import ApiOrientation, GroundTruthOrientation, LearnedOrientation

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _walk(n: int = 3000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth random 2-D walk ``p (n, 2)`` m at 100 Hz and its timestamps."""
    rng = np.random.default_rng(seed)
    heading = np.cumsum(rng.normal(0, 0.02, n))
    v = 1.2 + 0.3 * np.sin(np.arange(n) / 50.0)
    p = np.cumsum(np.stack([v * np.cos(heading), v * np.sin(heading)], 1) * 0.01, axis=0)
    return p - p[0], np.arange(n) * 0.01


@pytest.mark.parametrize("n, window", [(3000, 2000), (2001, 2000), (2500, 100), (7, 3)])
def test_chaining_ground_truth_displacements_reproduces_the_trajectory(n, window):
    p, _ = _walk(n)
    p = torch.tensor(p) + torch.tensor([3.0, -2.0])
    starts = window_starts(n, window)
    relative = [p[s:s + window] - p[s] for s in starts]
    assert sum(len(r) for r in relative) - (len(starts) - 1) == n  # windows share one sample each
    out = chain_windows(relative, starts, n, start_xy=p[0])
    assert torch.allclose(out, p, atol=1e-9)


def _meta(name="b/known/0"):
    return TrajectoryMeta(name=name, dataset="sim", source=f"{name}.feather", building=1, split="known")


def _device_readings(acc_world, gyr_world, q):
    """What a phone at attitude ``q`` (device → world) measures for world-frame vectors."""
    qc = quat_conj(q)
    return quat_rotate(qc, acc_world), quat_rotate(qc, gyr_world)


def test_world_frame_inputs_do_not_depend_on_how_the_phone_is_held():
    n = 500
    rng = np.random.default_rng(1)
    acc_world = np.column_stack([rng.normal(0, 1, (n, 2)), 9.80665 + rng.normal(0, 0.5, n)])
    gyr_world = rng.normal(0, 0.3, (n, 3))
    t = np.arange(n) * 0.01
    inputs = []
    for attitude in ([1.0, 0, 0, 0], [0.5, 0.5, -0.5, 0.5]):  # upright, and rotated 120° about (1,-1,1)
        wobble = from_yaw(0.3 * np.sin(t))  # a slowly turning grip on top
        q = quat_mul(wobble, np.broadcast_to(np.array(attitude) / np.linalg.norm(attitude), (n, 4)).copy())
        acc, gyr = _device_readings(acc_world, gyr_world, q)
        traj = Trajectory(t=t, acc=acc, gyr=gyr, mag=np.zeros((n, 3)), meta=_meta(), q_gt=q,
                          p_gt=np.zeros((n, 3)))
        inputs.append(world_frame_inputs(traj, GroundTruthOrientation()(traj)))
    np.testing.assert_allclose(inputs[0], inputs[1], atol=1e-4)
    # gravity removed: the vertical linear acceleration is what is left above g
    np.testing.assert_allclose(inputs[0][:, 2], acc_world[:, 2] - 9.80665, atol=1e-4)


def test_api_source_uses_the_initial_heading_only():
    n = 3000
    t = np.arange(n) * 0.01
    q_gt = from_yaw(np.linspace(0, 2, n))
    drift = np.where(t > 10, 0.5 * (t - 10) / 20, 0.0)  # the API drifts after 10 s
    q_api = quat_mul(from_yaw(1.3 + drift), q_gt)  # its own frame: 1.3 rad heading offset
    traj = Trajectory(t=t, acc=np.zeros((n, 3)), gyr=np.zeros((n, 3)), mag=np.zeros((n, 3)), meta=_meta(),
                      q_gt=q_gt, q_api=q_api, p_gt=np.zeros((n, 3)))
    q = ApiOrientation(align_s=5.0)(traj)
    from idol_lightning.metrics import orientation_errors

    err = orientation_errors(q_gt, q).numpy()
    assert err[t <= 10].max() < 1e-6  # the start is aligned exactly
    np.testing.assert_allclose(err[-1], 0.5, atol=1e-3)  # the drift is kept: no whole-trajectory oracle
    oracle = orientation_errors(q_gt, ApiOrientation(align_s=None)(traj)).numpy()
    assert oracle[-1] < err[-1]


def test_learned_source_without_a_checkpoint_says_how_to_make_one(tmp_path):
    n = 10
    traj = Trajectory(t=np.arange(n) * 0.01, acc=np.zeros((n, 3)), gyr=np.zeros((n, 3)), mag=np.zeros((n, 3)),
                      meta=_meta())
    source = LearnedOrientation(runs_dir=str(tmp_path / "nothing"))
    with pytest.raises(ValueError, match="make table1"):
        source(traj)
    with pytest.raises(ValueError, match="variant"):
        LearnedOrientation(variant="vqf")


def test_window_loss_is_zero_for_the_truth_and_ignores_masked_steps():
    p, _ = _walk(200)
    p = torch.tensor(p, dtype=torch.float32)[None] + 5.0
    mask = torch.ones(1, 200, dtype=torch.bool)
    assert masked_window_mse(p - p[:, :1], p, mask) == 0
    wrong = (p - p[:, :1]).clone()
    wrong[:, 100:] += 1.0
    mask[:, 100:] = False
    assert masked_window_mse(wrong, p, mask) == 0
    mask[:, 0] = False  # a window whose start is unknown is not scored
    assert masked_window_mse(wrong + 3.0, p, mask) == 0


def test_local_loss_is_zero_for_the_truth_and_any_offset_and_ignores_masked_steps():
    p, _ = _walk(300)
    p = torch.tensor(p)[None]
    mask = torch.ones(1, 300, dtype=torch.bool)
    assert masked_local_mse(p - p[:, :1], p, mask, 50) < 1e-20
    assert masked_local_mse(p + 7.0, p, mask, 50) < 1e-20  # relative positions: any offset cancels
    wrong = p.clone()
    wrong[:, 280:] += 1.0
    assert masked_local_mse(wrong, p, mask, 50) > 0
    mask[:, 280:] = False
    assert masked_local_mse(wrong, p, mask, 50) == 0
    assert masked_local_mse(wrong, p, mask, 300) == 0  # a window no longer than the horizon
    with pytest.raises(ValueError, match="horizon"):
        masked_local_mse(wrong, p, mask, 0)


def _wiggle_and_drift(n: int = 2000, stride_hz: float = 0.85):
    """A straight 20-s walk at 1.2 m/s and two estimates of it (relative to the window start): one with
    a 30-cm sideways oscillation at the stride frequency, one with a 5-cm/s velocity bias along it."""
    t = torch.arange(n, dtype=torch.float64) * 0.01
    p = torch.stack([1.2 * t, torch.zeros_like(t)], -1)[None]
    wiggle = p + torch.stack([torch.zeros_like(t), 0.3 * torch.sin(2 * math.pi * stride_hz * t)], -1)
    drift = p + torch.stack([0.05 * t, torch.zeros_like(t)], -1)
    return p, wiggle, drift, torch.ones(1, n, dtype=torch.bool)


def test_the_window_loss_hardly_sees_a_stride_wiggle_the_local_loss_does():
    """Why IDOL's paths wiggle (docs/position.md): on a 2000-step window the paper's loss weighs a 30-cm
    stride oscillation at a seventh of a 5-cm/s drift; the displacement over 0.5 s weighs it hundreds of
    times more than the drift, so the local term is what removes the oscillation."""
    p, wiggle, drift, mask = _wiggle_and_drift()
    window = masked_window_mse(wiggle, p, mask) / masked_window_mse(drift, p, mask)
    local = masked_local_mse(wiggle, p, mask, 50) / masked_local_mse(drift, p, mask, 50)
    assert window == pytest.approx(0.135, rel=0.05)  # (0.3² / 4) / (0.05² · 20² / 6)
    assert local > 100


def test_training_loss_adds_the_weighted_local_term():
    torch.manual_seed(0)
    batch = {"x": torch.randn(2, 120, 6), "dt": torch.full((2, 120), 0.01), "mask": torch.ones(2, 120, dtype=torch.bool)}
    batch["p"] = torch.cumsum(torch.randn(2, 120, 2) * 0.01, dim=1)
    net = PositionNet(hidden_size=8, fc_sizes=(8, 8))
    with torch.no_grad():
        paper = PositionModule(net=net, test_window=100).training_loss(batch)
        both = PositionModule(net=net, test_window=100, local_weight=2.0, local_horizon=30).training_loss(batch)
        rel = net.relative_positions(batch["x"], batch["dt"])
        expected = masked_window_mse(rel, batch["p"], batch["mask"]) + 2.0 * masked_local_mse(rel, batch["p"], batch["mask"], 30)
        assert both == pytest.approx(float(expected), rel=1e-5)
    assert both > paper
    with pytest.raises(ConfigError, match="local_weight"):
        PositionModule(net=net, local_weight=-1.0)


def test_position_net_shapes_and_whole_trajectory_positions():
    net = PositionNet()
    x, dt = torch.randn(3, 150, 6), torch.full((3, 150), 0.01)
    assert net(x).shape == (3, 150, 2)
    rel = net.relative_positions(x, dt)
    assert rel.shape == (3, 150, 2) and torch.all(rel[:, 0] == 0)
    start = torch.tensor([1.0, 2.0])
    with torch.no_grad():
        pos = trajectory_positions(net, x[0].repeat(3, 1), dt[0].repeat(3), start, window=120)
    assert pos.shape == (450, 2) and torch.allclose(pos[0], start)


def test_idol_position_fast_dev_run_through_train_py(tiny_root, tmp_path):
    from test_train_loop import _run

    out = tmp_path / "run"
    _run("train.py", ["+experiment=idol_position", "+debug=fast_dev_run", f"data.root={tiny_root}",
                      f"hydra.run.dir={out}"], tmp_path)
    import pandas as pd

    files = sorted((out / "predictions").rglob("*.feather"))
    assert files, "the position test stage wrote no prediction files"
    assert {"timestamp", "posX", "posY"} <= set(pd.read_feather(files[0]).columns)


@pytest.mark.parametrize("override, message", [
    ("orientation=learned", "make table1"),                            # no Table-1 run to take it from
    ("orientation=learned orientation.checkpoint=nope.ckpt", "nope.ckpt: no such file"),
])
def test_learned_orientation_without_a_checkpoint_is_one_line_exit_2(tiny_root, tmp_path, override, message):
    import os
    import subprocess
    import sys

    from test_train_loop import REPO

    env = {**os.environ, "WANDB_MODE": "disabled", "IDOL_ROOT": str(tmp_path), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "train.py"), "+experiment=idol_position", *override.split(),
                           f"data.root={tiny_root}", "+debug=fast_dev_run"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stdout + proc.stderr
    assert message in proc.stderr


def test_initial_heading_is_the_direction_of_the_first_metre_walked_not_of_standing_noise():
    from idol_lightning.modules.position_base import initial_heading

    g = torch.Generator().manual_seed(0)
    p = torch.zeros(700, 2)
    p[:300] = 0.02 * torch.randn(300, 2, generator=g)  # 3 s standing: position noise in every direction
    p[300:] = torch.stack([torch.zeros(400), torch.linspace(0.0, 4.0, 400)], dim=1)  # then north (+y)
    mask = torch.ones(700, dtype=torch.bool)
    assert abs(initial_heading(p, mask) - math.pi / 2) < 0.05
    assert initial_heading(torch.zeros(50, 2), mask[:50]) == 0.0  # never moves
