"""``idol-export``: the exported folder, run by ONNX Runtime, reproduces PipelinePredictor."""
from __future__ import annotations

import json

import numpy as np
import onnxruntime
import pytest
import torch

from deploy_fixture import WINDOW, sphere_calibration, write_checkpoints
from idol_lightning import geometry as G
from idol_lightning.cli.export import main
from idol_lightning.data.idol_reader import read_idol_root
from idol_lightning.deploy.export import ExportedPipeline
from idol_lightning.inference import PipelinePredictor

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def traj(tiny_root):
    """12 s of a simulated building-1 recording: 1200 samples, four windows of 250 and a partial one."""
    return read_idol_root(tiny_root, buildings=[1], splits=["known"])[0].slice(0, 1200)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory, traj):
    return write_checkpoints(tmp_path_factory.mktemp("ckpt"), {"idol/building1": sphere_calibration(traj)})


def _export(argv) -> int:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    return exit_info.value.code


def test_onnxruntime_on_the_exported_files_reproduces_the_pipeline(checkpoints, traj, tmp_path):
    out = tmp_path / "export"
    assert _export(["--ckpt", *map(str, checkpoints), "--out", str(out), "--q-scale", "0.01"]) == 0
    assert {p.name for p in out.iterdir()} == {"orientnet.onnx", "position_net.onnx", "ekf.json",
                                                "calibration.json", "pipeline.json", "README.md"}
    assert json.loads((out / "ekf.json").read_text())["q_scale"] == 0.01
    assert json.loads((out / "pipeline.json").read_text())["window"] == WINDOW
    assert "idol/building1" in json.loads((out / "calibration.json").read_text())["calibrations"]
    want = PipelinePredictor.from_checkpoints(*checkpoints, q_scale=0.01).predict(traj, start_xy=(1.0, 2.0))
    got = ExportedPipeline(out).predict(traj, start_xy=(1.0, 2.0))
    assert G.angle_error(got.q, want.q).max() < 1e-5
    np.testing.assert_allclose(got.P, want.P, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(got.pos, want.pos, rtol=0, atol=1e-5)
    assert np.linalg.norm(want.pos[-1] - want.pos[0]) > 0.1  # not a comparison of constants


def test_the_orientnet_file_is_plain_onnx(checkpoints, traj, tmp_path):
    """A consumer needs only onnxruntime: the README's inputs give the torch network's outputs."""
    from idol_lightning.inference import OrientationPredictor

    out = tmp_path / "export"
    assert _export(["--ckpt", str(checkpoints[0]), "--out", str(out)]) == 0
    assert not (out / "position_net.onnx").exists()
    predictor = OrientationPredictor.from_checkpoint(checkpoints[0])
    x = predictor.inputs(traj)
    session = onnxruntime.InferenceSession(str(out / "orientnet.onnx"), providers=["CPUExecutionProvider"])
    h = np.zeros(session.get_inputs()[1].shape, np.float32)
    q, cov, _, _ = session.run(None, {"x": x[None], "h": h, "c": h})
    q_ref, cov_ref, _ = predictor.network([x])
    torch.testing.assert_close(torch.from_numpy(q.astype(np.float64)), q_ref, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(torch.from_numpy(cov.astype(np.float64)), cov_ref, atol=1e-6, rtol=1e-4)


def test_export_of_a_missing_checkpoint_is_one_line(tmp_path, capsys):
    assert _export(["--ckpt", str(tmp_path / "nothing.ckpt"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "nothing.ckpt: checkpoint not found" in err and "Traceback" not in err
