"""make's training cells through Hydra's submitit launcher (conf/hydra/launcher/cell_*.yaml) and the
resume rule they share (``resume=true``: a completed run folder is skipped, an interrupted one goes on
from its ``last.ckpt``); the bench's training-throughput rows on a tiny case."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import hydra
import pytest
import torch
from omegaconf import OmegaConf

from conftest import compose
from idol_lightning.cli.train import completed_status, write_status
from idol_lightning.pipeline import resumed_ckpt_path

REPO = Path(__file__).resolve().parents[1]
# A tiny OrientNet run: one short epoch, no test stage.
TINY = ["+debug=tiny", "data.batch_size=8", "data.window=100", "model.hidden_size=8", "model.head_width=8",
        "trainer.max_epochs=1", "trainer.limit_train_batches=3", "trainer.limit_val_batches=1",
        "trainer.num_sanity_val_steps=0", "test=false", "logger=csv"]


def test_completed_status_reads_only_completed_runs(tmp_path):
    assert completed_status(tmp_path) is None
    write_status(tmp_path, "failed", error="boom")
    assert completed_status(tmp_path) is None
    (tmp_path / "status.json").write_text("{not json")
    assert completed_status(tmp_path) is None
    write_status(tmp_path, "completed", objective=0.5)
    assert completed_status(tmp_path)["objective"] == 0.5


def test_resume_takes_the_run_folders_last_checkpoint_only(tmp_path):
    cfg = OmegaConf.create({"ckpt_path": None, "resume": True, "task_name": "train",
                            "paths": {"log_dir": str(tmp_path / "logs")}})
    assert resumed_ckpt_path(cfg, tmp_path / "run") is None  # nothing to resume: from scratch
    earlier = tmp_path / "logs" / "train" / "runs" / "x" / "checkpoints"
    earlier.mkdir(parents=True)
    (earlier / "last.ckpt").write_bytes(b"")
    assert resumed_ckpt_path(cfg, tmp_path / "run") is None  # never another run's checkpoint
    own = tmp_path / "run" / "checkpoints"
    own.mkdir(parents=True)
    (own / "last.ckpt").write_bytes(b"")
    assert resumed_ckpt_path(cfg, tmp_path / "run") == str(own / "last.ckpt")
    cfg.resume = False
    assert resumed_ckpt_path(cfg, tmp_path / "run") is None


@pytest.mark.parametrize("launcher, plugin", [("cell_local", "LocalLauncher"), ("cell_slurm", "SlurmLauncher")])
def test_cell_launchers_compose_and_build(tmp_path, launcher, plugin):
    from hydra.core.hydra_config import HydraConfig

    compose("train", [f"hydra/launcher={launcher}", "resume=true"], tmp_path)
    config = HydraConfig.get().launcher
    assert config._target_ == f"hydra_plugins.hydra_submitit_launcher.submitit_launcher.{plugin}"
    assert config.cpus_per_task == 1 and config.tasks_per_node == 1
    hydra.utils.instantiate(config, submitit_folder=str(tmp_path / ".submitit"), name="cell")


def _train(args: list[str], env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "train.py", "-m", *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=600)


@pytest.mark.slow
def test_two_cells_through_submitit_local_complete_then_skip_and_resume(tmp_path, tiny_root):
    """Two cells (seeds 0 and 1) as two submitit_local jobs; run again, both are skipped; one marked
    interrupted (its status.json gone) and given a longer budget goes on from its last.ckpt."""
    env = {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1", "IDOL_TORCH_THREADS": "1",
           "PYTHONPATH": str(REPO)}
    sweep = tmp_path / "cells"
    args = ["hydra/launcher=cell_local", "resume=true", *TINY, f"data.root={tiny_root}", "seed=0,1",
            f"hydra.sweep.dir={sweep}"]
    first = _train(args, env)
    assert first.returncode == 0, first.stderr[-3000:]
    jobs = [sweep / "0", sweep / "1"]
    for job in jobs:
        assert completed_status(job) is not None, (job, list(job.iterdir()))
        assert (job / "checkpoints" / "last.ckpt").is_file()
    assert len(list((sweep / ".submitit").glob("*/*_log.out"))) == 2  # one submitit job per cell
    stamps = [(job / "status.json").stat().st_mtime_ns for job in jobs]

    again = _train(args, env)
    assert again.returncode == 0, again.stderr[-3000:]
    assert [(job / "status.json").stat().st_mtime_ns for job in jobs] == stamps  # skipped, not retrained

    steps = torch.load(jobs[1] / "checkpoints" / "last.ckpt", weights_only=False)["global_step"]
    (jobs[1] / "status.json").unlink()  # as if the job had been killed before it finished
    resumed = _train([*args, "trainer.max_epochs=2"], env)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert (jobs[0] / "status.json").stat().st_mtime_ns == stamps[0]
    assert completed_status(jobs[1]) is not None
    logs = "".join(p.read_text() for p in (sweep / ".submitit").glob("*/*_log.*"))
    assert f"resume=true: continuing from {jobs[1] / 'checkpoints' / 'last.ckpt'}" in logs
    assert torch.load(jobs[1] / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == 2 * steps
    assert json.loads((jobs[1] / "status.json").read_text())["status"] == "completed"


def test_bench_training_rows_on_a_tiny_case(tmp_path, tiny_root):
    """``make bench``'s training section: per model a ratio row and a roofline row, then the
    paper-scale cost; on a tiny network, one step of each loop."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        import bench
        import training_throughput as tt
    finally:
        sys.path.remove(str(REPO / "benchmarks"))
    case = tt.Case("tiny RoNIN-LSTM", "ronin_lstm", ("model.hidden_size=8", "model.num_layers=1",
                                                      "data.batch_size=8", "data.window=50"))
    threads = torch.get_num_threads()
    try:
        gemm, results = tt.measure_all(tiny_root, tmp_path, cases=[case], log=lambda _: None, warmup=1,
                                       repeats=2, steps=2)
    finally:
        torch.set_num_threads(threads)
    (r,) = results
    assert len(r.bare) == len(r.lightning) == 2 and min(r.bare + r.lightning) > 0
    assert r.flops_per_step == pytest.approx(3 * tt.lstm_forward_flops(torch.nn.LSTM(6, 8), 8, 50), rel=0.5)
    rows = bench.training_rows(gemm, results, tt.paper_training_s(results))
    assert [row.section for row in rows] == ["training roofline", "training throughput", "training roofline",
                                             "paper-scale training"]
    assert rows[1].unit == "Lightning / bare torch" and rows[1].value == pytest.approx(r.ratio)
    assert 0 < rows[2].value < 100 and rows[3].value > 0
