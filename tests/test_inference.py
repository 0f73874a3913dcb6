"""OrientNet (+ EKF) inference: one at a time, padded batches and chunked streaming agree."""
from pathlib import Path

import numpy as np
import pytest
import torch

from idol_lightning import geometry as G
from idol_lightning import inference
from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.inference import OrientationPredictor
from idol_lightning.models.orientnet import OrientNet
from idol_lightning.modules.orientation_module import OrientationModule

RATE = 100.0


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def predictor() -> OrientationPredictor:
    """A small untrained OrientNet; building 2's magnetometer calibration differs from building 1's."""
    torch.manual_seed(0)
    module = OrientationModule(net=OrientNet(hidden_size=8, head_width=8), optimizer=None)
    with torch.no_grad():  # larger output weights: orientations and covariances vary along a trajectory
        for head in (module.net.orientation_head, module.net.covariance_head):
            head[-1].weight.mul_(20.0)
    cal = {"idol/building1": MagCalibration(np.zeros(3), np.eye(3) / 40.0, 40.0),
           "idol/building2": MagCalibration(np.array([30.0, -20.0, 10.0]), np.diag([0.02, 0.03, 0.025]), 40.0)}
    return OrientationPredictor(module, cal)


def make_trajectory(n: int, seed: int, building: int = 1, t0: float = 1.6e9) -> Trajectory:
    """Random smooth IMU signals with jittered timestamps (no ground truth needed here)."""
    rng = np.random.default_rng(seed)
    t = t0 + np.cumsum(np.full(n, 1.0 / RATE) * rng.uniform(0.9, 1.1, n))
    phase = rng.uniform(0, 2 * np.pi, (1, 9))
    s = np.sin(2 * np.pi * rng.uniform(0.1, 1.0, (1, 9)) * (t - t0)[:, None] + phase)
    name = f"building{building}/known/{seed}"
    meta = TrajectoryMeta(name=name, dataset="idol", source=Path(f"{name}.feather"), building=building, split="known")
    return Trajectory(t=t, acc=3.0 * s[:, :3] + [0.0, 0.0, 9.8], gyr=1.5 * s[:, 3:6], mag=40.0 * s[:, 6:], meta=meta)


def assert_same_filter_output(got, want, atol_rad=1e-5):
    (q, P), (q_ref, P_ref) = got, want
    assert q.shape == q_ref.shape and P.shape == P_ref.shape
    assert G.angle_error(q, q_ref).max() < atol_rad
    np.testing.assert_allclose(P, P_ref, rtol=1e-4, atol=1e-9)


@pytest.mark.parametrize("count", [3, 11])  # batches of several sizes, padded to the longest
def test_many_equals_one_at_a_time_in_the_given_order(predictor, count):
    rng = np.random.default_rng(count)
    trajectories = [make_trajectory(int(n), seed=i, building=1 + i % 2)
                    for i, n in enumerate(rng.integers(1, 400, count))]
    trajectories[0] = make_trajectory(1, seed=99)  # a single sample: no propagation at all
    one_at_a_time = [predictor.orientnet_ekf(traj, q_scale=0.01) for traj in trajectories]
    for batch_size in (count, 2):
        many = predictor.orientnet_ekf_many(trajectories, q_scale=0.01, batch_size=batch_size)
        assert len(many) == count
        for got, want in zip(many, one_at_a_time):
            assert_same_filter_output(got, want)
    # The calibration of each trajectory's own building is used: building 2's data through
    # building 1's calibration gives another result.
    assert trajectories[1].meta.building == 2
    other = predictor.orientnet_ekf(trajectories[1], q_scale=0.01, calibration=predictor.calibrations["idol/building1"])
    assert G.angle_error(other[0], one_at_a_time[1][0]).max() > 1e-3


def test_the_ekf_fuses_the_gyro_into_orientnet(predictor):
    traj = make_trajectory(300, seed=5)
    q_net, cov_net = predictor.orientnet(traj)
    q, P = predictor.orientnet_ekf(traj)
    assert G.angle_error(q, q_net).max() > 1e-3
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    assert (np.linalg.eigvalsh(P) > 0).all()
    assert (np.trace(P, axis1=1, axis2=2)[1:] < np.trace(cov_net, axis1=1, axis2=2)[1:]).all()


def test_network_runs_in_time_chunks_with_the_state_carried(predictor, monkeypatch):
    traj = make_trajectory(500, seed=6)
    x = torch.from_numpy(predictor.inputs(traj))[None]
    with torch.no_grad():
        q_whole, chol, _ = predictor.module.net(x)
    monkeypatch.setattr(inference, "TIME_CHUNK", 64)
    q, cov = predictor.orientnet(traj)
    np.testing.assert_allclose(q, q_whole[0].double().numpy(), atol=1e-6)
    np.testing.assert_allclose(cov, (chol @ chol.transpose(-1, -2))[0].double().numpy(), rtol=1e-5, atol=1e-9)


def test_stream_in_chunks_equals_the_whole_recording(predictor):
    traj = make_trajectory(730, seed=7, building=2)
    want = predictor.orientnet_ekf(traj, q_scale=0.02)
    for bounds in ([0, 100, 200, 300, 400, 500, 600, 700, 730], [0, 1, 2, 250, 251, 730]):
        stream = predictor.stream(q_scale=0.02)
        outputs = [stream.push(traj.slice(a, b)) for a, b in zip(bounds[:-1], bounds[1:])]
        got = (np.concatenate([o[0] for o in outputs]), np.concatenate([o[1] for o in outputs]))
        assert_same_filter_output(got, want)
    assert stream.calibration is predictor.calibrations["idol/building2"]


def test_stream_rejects_chunks_out_of_order(predictor):
    traj = make_trajectory(200, seed=8)
    stream = predictor.stream()
    stream.push(traj.slice(0, 100))
    with pytest.raises(ValueError, match="not after the previous chunk"):
        stream.push(traj.slice(50, 150))


def test_bad_inputs_raise_clear_errors(predictor):
    empty = make_trajectory(5, seed=9).slice(0, 0)
    with pytest.raises(ValueError, match=r"building1/known/9\.feather: trajectory is empty"):
        predictor.orientnet_ekf_many([make_trajectory(5, seed=1), empty])
    with pytest.raises(ValueError, match="batch_size"):
        predictor.orientnet_ekf_many([empty], batch_size=0)
