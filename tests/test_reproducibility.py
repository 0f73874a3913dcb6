"""Two train.py runs with the same seed give the same metrics and weights on CPU (within 1e-5); every run folder
holds the seed, the data fingerprint and the resolved config."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import torch
import yaml

from idol_lightning.utils.run_metadata import data_fingerprint

REPO = Path(__file__).resolve().parents[1]
TINY = ["data.batch_size=8", "data.window=100", "data.stride=200", "model.hidden_size=8", "model.head_width=8", "model.dropout=0.3",
        "trainer.max_epochs=2", "trainer.limit_val_batches=1", "trainer.num_sanity_val_steps=0", "logger=csv",
        "trainer.log_every_n_steps=1", "seed=7", "test=false"]


def _start(overrides: list[str], cwd: Path, hash_seed: str) -> subprocess.Popen:
    env = {**os.environ, "WANDB_MODE": "disabled", "IDOL_ROOT": str(cwd), "OMP_NUM_THREADS": "1",
           "PYTHONHASHSEED": hash_seed}
    return subprocess.Popen([sys.executable, str(REPO / "train.py"), *overrides], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_same_seed_same_metrics_and_metadata(tiny_root, tmp_path):
    runs = [tmp_path / "a", tmp_path / "b"]
    # different hash seeds: Python's string hashing must not leak into the results
    procs = [_start([f"data.root={tiny_root}", *TINY, f"hydra.run.dir={run}"], tmp_path, hash_seed)
             for run, hash_seed in zip(runs, ("1", "2"))]
    for proc in procs:
        out, _ = proc.communicate(timeout=600)
        assert proc.returncode == 0, out[-3000:]

    logged = [pd.read_csv(run / "csv" / "version_0" / "metrics.csv") for run in runs]
    # tiny building 1: one train/ recording to fit, the other validates (issue 9: never validate on a fit one)
    assert logged[0]["train/loss_step"].notna().sum() == 6 and logged[0]["val/orient_rmse"].notna().sum() == 2
    # Two processes: equal within 1e-5 (relative), not bit for bit, so that a harmless difference in the last
    # bits cannot fail the test; a seed or hash-seed leak changes the initial weights and the data order,
    # i.e. weights and losses by 1e-3 and more.
    pd.testing.assert_frame_equal(logged[0], logged[1], check_exact=False, rtol=1e-5, atol=1e-8)
    weights = [torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)["state_dict"] for run in runs]
    assert weights[0].keys() == weights[1].keys()
    for name in weights[0]:
        torch.testing.assert_close(weights[1][name], weights[0][name], rtol=1e-5, atol=1e-7, msg=name)

    for run in runs:
        meta = json.loads((run / "run_metadata.json").read_text())
        assert meta["seed"] == 7
        assert meta["data_root"] == str(tiny_root)
        assert meta["data_fingerprint"] == data_fingerprint(tiny_root)
        config = yaml.safe_load((run / "config.yaml").read_text())
        assert config["seed"] == 7 and config["data"]["root"] == str(tiny_root)
        assert config["model"]["dropout"] == 0.3  # resolved: the run's values, not the defaults


def test_fingerprint_changes_with_the_data(tmp_path):
    root = tmp_path / "root"
    (root / "building1" / "train").mkdir(parents=True)
    (root / "building1" / "train" / "0.feather").write_bytes(b"x" * 10)
    (root / "building1" / "train" / "metadata.json").write_text('{"0": {"subjectID": 1, "calibration": false}}')
    first = data_fingerprint(root)
    (root / "building1" / "train" / "metadata.json").write_text('{"0": {"subjectID": 2, "calibration": false}}')
    relabelled = data_fingerprint(root)
    (root / "building1" / "train" / "1.feather").write_bytes(b"y")
    added = data_fingerprint(root)
    assert len({first, relabelled, added}) == 3
    assert data_fingerprint(tmp_path / "absent") == "missing"
