"""The networks in ONNX Runtime (the streams' default backend) give the torch modules' outputs."""

import numpy as np
import pytest
import torch

from idol_lightning.inference import OrientationPredictor, PositionPredictor
from idol_lightning.models.orientnet import OrientNet
from idol_lightning.models.position_net import PositionNet
from idol_lightning.modules.orientation_module import OrientationModule
from idol_lightning.modules.position_module import PositionModule
from idol_lightning.onnx_inference import OnnxOrientNet, OnnxRelativePositions, check_backend

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("magnetometer", [True, False])
def test_orientnet_in_onnxruntime_equals_torch_over_chunks_of_any_length(magnetometer):
    torch.manual_seed(0)
    net = OrientNet(hidden_size=16, head_width=8, magnetometer=magnetometer).eval()
    onnx = OnnxOrientNet(net)
    x = torch.randn(1, 357, 9)
    with torch.no_grad():
        q_ref, chol_ref, _ = net(x)
    cov_ref = chol_ref @ chol_ref.transpose(-1, -2)
    state, qs, covs = None, [], []
    for a, b in [(0, 1), (1, 100), (100, 357)]:  # one sample, a 1-s chunk, an odd length; state carried
        q, cov, state = onnx(x[0, a:b].numpy(), state)
        assert q.dtype == torch.float64 and q.shape == (1, b - a, 4) and cov.shape == (1, b - a, 3, 3)
        qs.append(q)
        covs.append(cov)
    torch.testing.assert_close(torch.cat(qs, 1), q_ref.double(), atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(torch.cat(covs, 1), cov_ref.double(), atol=1e-6, rtol=1e-4)


@pytest.mark.parametrize("shape", [(1, 2), (3, 100), (2, 357)])
def test_position_net_in_onnxruntime_equals_torch_for_any_batch_and_length(shape):
    torch.manual_seed(1)
    net = PositionNet(hidden_size=16, fc_sizes=(8, 8)).eval()
    onnx = OnnxRelativePositions(net)
    x, dt = torch.randn(*shape, 6), torch.full(shape, 0.01)
    with torch.no_grad():
        expected = net.relative_positions(x, dt)
    torch.testing.assert_close(onnx(x, dt), expected, atol=1e-5, rtol=1e-4)


def test_predictors_keep_one_session_and_both_backends_agree():
    torch.manual_seed(2)
    orientation = OrientationPredictor(OrientationModule(net=OrientNet(hidden_size=8, head_width=8), optimizer=None), {})
    assert orientation.onnx() is orientation.onnx()
    position = PositionPredictor(PositionModule(net=PositionNet(hidden_size=8, fc_sizes=(8, 8)), test_window=50))
    x, dt = torch.randn(2, 50, 6), torch.full((2, 50), 0.01)
    torch.testing.assert_close(position.relative_positions(x, dt, "onnxruntime"),
                               position.relative_positions(x, dt, "torch"), atol=1e-5, rtol=1e-4)
    session = position._onnx
    position.relative_positions(x, dt)  # the default backend, the same session
    assert session is not None and position._onnx is session


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown streaming backend 'tensorrt'.*onnxruntime"):
        check_backend("tensorrt")
    assert np.all([check_backend(b) == b for b in ("onnxruntime", "torch")])
