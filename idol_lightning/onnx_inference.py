"""ONNX Runtime sessions of OrientNet and the position net, for streaming at batch 1 on the CPU.

At batch 1 the LSTMs are matrix-vector products, where the cost of each framework call, not the
arithmetic, sets the speed. The networks are exported once per predictor and run by ONNX Runtime
on one thread: one session call per chunk runs the LSTM, both heads and ``Σ = L Lᵀ`` (OrientNet),
or the BiLSTM, the head and the cumulative sum (position net). The outputs equal the torch
modules' to float32 rounding (``tests/test_onnx_inference.py``); the speed is in ``make bench``
(docs/benchmarks.md).

Exporter: the TorchScript-based one (``torch.onnx.export(..., dynamo=False)``), deprecated since
torch 2.9 and still present in the pinned torch 2.13. The ``torch.export``-based exporter specialises an ``nn.LSTM``'s
sequence length to the example's (its LSTM decomposition guards on the length), so a stream
could not take chunks or windows of another length; the TorchScript exporter writes one ONNX
``LSTM`` node with the time and batch dimensions dynamic, in well under a second.
"""
from __future__ import annotations

import io
import warnings
from typing import Optional

import numpy as np
import torch
from torch import nn

from idol_lightning.models.covariance import covariance_from_cholesky
from idol_lightning.models.orientnet import OrientNet

BACKENDS = ("onnxruntime", "torch")  # streaming backends; the first is the default

LstmState = tuple[np.ndarray, np.ndarray]  # (h, c), each (layers, 1, hidden) float32


def check_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"unknown streaming backend {backend!r}; choose one of {BACKENDS}")
    return backend


def export_onnx(module: nn.Module, args: tuple, inputs: list[str], outputs: list[str],
                dynamic_axes: dict[str, dict[int, str]]) -> bytes:
    """``module`` exported to an ONNX model (bytes) by the TorchScript-based exporter (module docstring)."""
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # The exporter's deprecation notice, and its tracer's notes on the LSTM's shape checks
        # (constant for a given network) and on batch sizes (the state's batch is 1, as used).
        warnings.simplefilter("ignore")
        torch.onnx.export(module.eval(), args, buffer, dynamo=False, input_names=inputs, output_names=outputs,
                          dynamic_axes=dynamic_axes)
    return buffer.getvalue()


def load_session(model: bytes | str):
    """A one-thread CPU ONNX Runtime session of ``model`` (ONNX bytes, or the path of an ``.onnx`` file)."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    return onnxruntime.InferenceSession(model, options, providers=["CPUExecutionProvider"])


class _OrientNetGraph(nn.Module):
    """OrientNet with the covariance formed: ``x (1, T, 9)``, ``h, c`` → ``q``, ``Σ``, ``h``, ``c``."""

    def __init__(self, net: OrientNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor):
        q, chol, (h, c) = self.net(x, (h, c))
        return q, covariance_from_cholesky(chol), h, c


class OnnxOrientNet:
    """OrientNet at batch 1 in ONNX Runtime: :meth:`__call__` is
    :meth:`~idol_lightning.inference.OrientationPredictor.network` for one input. ``model``: the
    exported ONNX bytes (``idol-export`` writes them to a file)."""

    def __init__(self, net: OrientNet) -> None:
        lstm = net.lstm
        self.state_shape = (lstm.num_layers, 1, lstm.hidden_size)
        zeros = torch.zeros(self.state_shape)
        example = torch.zeros(1, 100, 9)  # OrientNet drops the magnetometer columns itself when told to
        self.model = export_onnx(_OrientNetGraph(net), (example, zeros, zeros), ["x", "h", "c"],
                                 ["q", "cov", "h_out", "c_out"], {"x": {1: "time"}, "q": {1: "time"},
                                                                  "cov": {1: "time"}})
        self.session = load_session(self.model)

    @classmethod
    def load(cls, path: str) -> "OnnxOrientNet":
        """From an ``.onnx`` file this class exported (``model``); the LSTM state's shape from its ``h`` input."""
        self = cls.__new__(cls)
        self.model, self.session = None, load_session(str(path))
        self.state_shape = tuple(next(i for i in self.session.get_inputs() if i.name == "h").shape)
        return self

    def __call__(self, inputs: np.ndarray, state: Optional[LstmState] = None):
        """``inputs (N, 9)`` float32 → ``q (1, N, 4)``, ``Σ (1, N, 3, 3)`` rad² (float64 tensors) and
        the LSTM state to pass back for the next chunk (zeros when ``state`` is None)."""
        if state is None:
            state = (np.zeros(self.state_shape, np.float32), np.zeros(self.state_shape, np.float32))
        q, cov, h, c = self.session.run(None, {"x": np.ascontiguousarray(inputs, np.float32)[None],
                                               "h": state[0], "c": state[1]})
        return torch.from_numpy(q.astype(np.float64)), torch.from_numpy(cov.astype(np.float64)), (h, c)


class _RelativePositionsGraph(nn.Module):
    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        return self.net.relative_positions(x, dt)


class OnnxRelativePositions:
    """A position net's ``relative_positions(x (B, T, 6), dt (B, T))`` → ``(B, T, 2)`` m in ONNX Runtime."""

    def __init__(self, net: nn.Module, inputs: int = 6) -> None:
        axes = {0: "batch", 1: "time"}
        self.model = export_onnx(_RelativePositionsGraph(net), (torch.zeros(2, 100, inputs), torch.zeros(2, 100)),
                                 ["x", "dt"], ["relative"], {"x": axes, "dt": axes, "relative": axes})
        self.session = load_session(self.model)

    @classmethod
    def load(cls, path: str) -> "OnnxRelativePositions":
        """From an ``.onnx`` file this class exported (``model``)."""
        self = cls.__new__(cls)
        self.model, self.session = None, load_session(str(path))
        return self

    def relative_positions(self, x: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        """:meth:`__call__`, under the position nets' method name (for the window chaining)."""
        return self(x, dt)

    def __call__(self, x: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        out, = self.session.run(None, {"x": np.ascontiguousarray(x.numpy(), np.float32),
                                       "dt": np.ascontiguousarray(dt.numpy(), np.float32)})
        return torch.from_numpy(out)
