"""The full pipeline (OrientNet + EKF → world frame → position net) streamed in chunks equals it offline."""

import lightning
import numpy as np
import pytest
import torch

from idol_lightning import geometry as G
from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.data.idol_reader import read_idol_root
from idol_lightning.inference import OrientationPredictor, PipelinePredictor, PositionPredictor
from idol_lightning.models.orientnet import OrientNet
from idol_lightning.models.position_net import PositionNet
from idol_lightning.modules.orientation_module import OrientationModule
from idol_lightning.modules.position_module import PositionModule

pytestmark = pytest.mark.usefixtures("one_torch_thread")

WINDOW = 250  # samples: 1-s chunks (100) do not divide it, nor the 249-sample window stride


def small_modules() -> tuple[OrientationModule, PositionModule]:
    """Untrained, seeded small networks; larger output weights so positions move along the trajectory."""
    torch.manual_seed(0)
    orientation = OrientationModule(net=OrientNet(hidden_size=8, head_width=8), optimizer=None)
    position = PositionModule(net=PositionNet(hidden_size=8, fc_sizes=(8, 8)), test_window=WINDOW)
    with torch.no_grad():
        position.net.head[-1].weight.mul_(20.0)
    return orientation, position


@pytest.fixture(scope="module")
def traj(tiny_root):
    """The first 25 s of a simulated building-1 recording (2500 samples at 100 Hz)."""
    return read_idol_root(tiny_root, buildings=[1], splits=["known"])[0].slice(0, 2500)


@pytest.fixture(scope="module")
def calibration(traj) -> MagCalibration:
    offset = traj.mag.mean(axis=0)
    radius = float(np.linalg.norm(traj.mag - offset, axis=1).mean())
    return MagCalibration(offset, np.eye(3) / radius, radius)


@pytest.fixture(scope="module")
def pipeline(calibration) -> PipelinePredictor:
    orientation, position = small_modules()
    return PipelinePredictor(OrientationPredictor(orientation, {"idol/building1": calibration}),
                             PositionPredictor(position), q_scale=0.01)


def run_stream(pipeline, traj, bounds, start_xy, backend="onnxruntime"):
    """Stream ``traj`` in chunks ``[bounds[i], bounds[i+1])``, flush, and concatenate the outputs."""
    stream = pipeline.stream(start_xy=start_xy, backend=backend)
    outputs = [stream.push(traj.slice(a, b)) for a, b in zip(bounds[:-1], bounds[1:])] + [stream.flush()]
    expected_index = 0
    for out in outputs:  # positions come in order, without gaps or repeats
        assert out.pos_index == expected_index and len(out.pos) == len(out.pos_t)
        expected_index += len(out.pos)
    return outputs


@pytest.mark.parametrize("backend", ["onnxruntime", "torch"])
@pytest.mark.parametrize("n, chunk", [(2500, 100), (2500, 37), (2500, 1000), (1 + 4 * (WINDOW - 1), 100),
                                      (180, 100), (1, 1)])
def test_stream_in_chunks_equals_the_offline_pipeline(pipeline, traj, n, chunk, backend):
    """1-s chunks; chunks that divide neither the window nor its stride; chunks completing several
    windows at once; a recording whose last window ends on its last sample (the flush returns nothing);
    one shorter than a window (all positions at the flush); a single sample. Both backends (the
    offline pipeline always runs torch)."""
    part = traj.slice(0, n)
    start_xy = (3.0, -2.0)
    want = pipeline.predict(part, start_xy=start_xy)
    outputs = run_stream(pipeline, part, list(range(0, n, chunk)) + [n], start_xy, backend)
    q = np.concatenate([o.q for o in outputs])
    P = np.concatenate([o.P for o in outputs])
    pos = np.concatenate([o.pos for o in outputs])
    assert q.shape == (n, 4) and P.shape == (n, 3, 3) and pos.shape == (n, 2)
    assert G.angle_error(q, want.q).max() < 1e-5
    np.testing.assert_allclose(P, want.P, rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(pos, want.pos, atol=1e-4)
    np.testing.assert_array_equal(np.concatenate([o.pos_t for o in outputs]), part.t)
    np.testing.assert_allclose(pos[0], start_xy)
    if n == 2500:  # the untrained net still moves: the comparison is not between constants
        assert np.linalg.norm(pos[-1] - pos[0]) > 0.1
    if n == 1 + 4 * (WINDOW - 1):
        assert len(outputs[-1].pos) == 0


def test_positions_come_when_a_window_completes(pipeline, traj):
    stream = pipeline.stream()
    lengths = [len(stream.push(traj.slice(a, a + 100)).pos) for a in range(0, 1000, 100)]
    # windows end at samples 249, 498, 747, 996: positions of 250, then 249 samples
    assert lengths == [0, 0, 250, 0, 249, 0, 0, 249, 0, 249]
    assert len(stream.flush().pos) == 1000 - 997
    with pytest.raises(ValueError, match="flushed"):
        stream.push(traj.slice(1000, 1100))


def test_from_checkpoints(tmp_path, traj, calibration, pipeline):
    """Checkpoints as Lightning writes them: the window defaults to the position checkpoint's test_window."""
    orientation, position = small_modules()
    version = lightning.__version__
    torch.save({"state_dict": orientation.state_dict(), "hyper_parameters": dict(orientation.hparams),
                "pytorch-lightning_version": version,
                "OrientationDataModule": {"calibrations": {"idol/building1": calibration.to_dict()}}},
               tmp_path / "orientnet.ckpt")
    torch.save({"state_dict": position.state_dict(), "hyper_parameters": dict(position.hparams),
                "pytorch-lightning_version": version}, tmp_path / "position.ckpt")
    loaded = PipelinePredictor.from_checkpoints(tmp_path / "orientnet.ckpt", tmp_path / "position.ckpt", q_scale=0.01)
    assert loaded.position.window == WINDOW
    part = traj.slice(0, 600)
    got, want = loaded.predict(part), pipeline.predict(part)
    np.testing.assert_allclose(got.pos, want.pos, atol=1e-6)
    assert PositionPredictor.from_checkpoint(tmp_path / "position.ckpt", window=100).window == 100
