"""Table 1 from training runs: two tiny multiruns through train.py, then ``idol-eval table1`` end to end;
run discovery, labels, checkpoint choice and BROAD handling on prepared run folders."""
from __future__ import annotations

import csv
import json
import shutil
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from conftest import BROAD_ROOT, compose
from idol_lightning.calibration.magnetometer import fit_ellipsoid
from idol_lightning.cli.table1 import table1_main
from idol_lightning.runs import BROAD_LABEL, best_checkpoint, find_runs, load_methods_config, run_label
from idol_lightning.data.broad_reader import BROAD_ATTRIBUTION, read_broad_root
from idol_lightning.evaluation.tables import TABLE1_SPEC, load_spec, run_table
from test_orientation_methods import save_checkpoint
from tolerant_compare import json_mismatches, text_mismatches

pytestmark = pytest.mark.usefixtures("one_torch_thread")
REPO = Path(__file__).resolve().parents[1]
BROAD = BROAD_ROOT
ALL_METHODS = ["api", "gyro", "madgwick", "mahony", "vqf", "muse", "brossard", "orientnet", "orientnet_ekf",
               "orientnet_ekf_chosen", "orientnet_ekf_tuned", "orientnet_ekf_bias"]
LEARNED = ["brossard", "orientnet", "orientnet_ekf", "orientnet_ekf_chosen", "orientnet_ekf_tuned", "orientnet_ekf_bias"]
BUILDINGS = ["building1", "building3"]


def _multirun(overrides: list[str], cwd: Path) -> None:
    env = {**os.environ, "WANDB_MODE": "disabled", "IDOL_ROOT": str(cwd), "PYTHONHASHSEED": "0"}
    proc = subprocess.run([sys.executable, str(REPO / "train.py"), "-m", *overrides], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    failed = sorted(cwd.rglob("FAILED"))  # a multirun goes on past a failed job
    assert not failed, failed[0].read_text()[-3000:]


def _read_csv(path: Path) -> dict[str, dict[str, str]]:
    with path.open() as f:
        return {row.pop(next(iter(row))): row for row in csv.DictReader(f)}


@pytest.fixture(scope="module")
def sweeps(tiny_root, tmp_path_factory):
    """Tiny OrientNet and Brossard multiruns over buildings 1 and 3, tested on their unknown/ subjects
    (tiny building 3 has a single known/ recording, all of it needed to fit; building 2's has no
    calibration segment and walking alone does not determine the magnetometer ellipsoid)."""
    base = tmp_path_factory.mktemp("table1")
    common = [f"data.root={tiny_root}", "building=b1,b3", "subjects=unknown", "trainer.max_epochs=1",
              "data.batch_size=8", "logger=csv", "~callbacks.progress_bar", "~callbacks.model_summary"]
    _multirun(["+experiment=table1_orientnet", *common, "model.hidden_size=8", "model.head_width=8",
               f"hydra.sweep.dir={base / 'orientnet'}"], base)
    _multirun(["+experiment=table1_brossard", *common, "data.window=1000", "data.stride=1000",
               "model.channels=[4,4,4,4]", "task.normalisation_batches=2", f"hydra.sweep.dir={base / 'brossard'}"],
              base)
    return base


@pytest.fixture(scope="module")
def table(sweeps):
    out = sweeps / "table"
    assert table1_main(["--orientnet-runs", str(sweeps / "orientnet"), "--brossard-runs", str(sweeps / "brossard"),
                        "--out", str(out), "--cross-building", "--oracle-sigma"]) == 0
    return out


@pytest.mark.slow  # 39-55 s: the whole Table 1 again through the CLI (the EKF choice grid per building)
def test_table1_spec_through_idol_eval_table_gives_the_same_markdown(sweeps, table, tmp_path):
    """``idol-eval table --spec conf/tables/table1.yaml`` as typed (from the repository) on the tiny
    runs writes the same tables as ``idol-eval table1`` (the ``table`` fixture) and prints them;
    without --cross-building / --oracle-sigma the spec's ``cross_building: false`` and
    ``oracle_sigma: false`` hold (the diagnostics the same but for the oracle rows)."""
    out = tmp_path / "spec"
    env = {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([str(Path(sys.executable).parent / "idol-eval"), "table", "--spec", "conf/tables/table1.yaml",
                           "--orientnet-runs", str(sweeps / "orientnet"), "--brossard-runs", str(sweeps / "brossard"),
                           "--out", str(out)], cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    # another process's numbers: equal to the last bits its floats may round differently (tolerant_compare)
    for name in ("table1.md", "table1.csv", "table1_heading_aligned.md", "building1/table1.md",
                 "building3/tuning.json"):
        assert text_mismatches((out / name).read_text(), (table / name).read_text()) == [], name
    assert (out / "table1.md").read_text() in proc.stdout
    assert not (out / "cross_building.md").exists()
    diagnostics = json.loads((out / "orientnet_diagnostics.json").read_text())
    with_oracle = json.loads((table / "orientnet_diagnostics.json").read_text())
    assert json_mismatches(diagnostics, {b: {k: v for k, v in d.items() if k != "oracle_sigma_ekf"}
                                         for b, d in with_oracle.items()}, rtol=1e-6) == []
    assert "oracle" not in (out / "orientnet_diagnostics.md").read_text()


def test_multiruns_write_one_run_folder_per_building(sweeps):
    for kind in ("orientnet", "brossard"):
        runs, notes = find_runs([sweeps / kind], kind)
        assert sorted(r.label for r in runs) == BUILDINGS and not notes
        assert all(r.checkpoint.name.startswith("epoch_") for r in runs)


def test_table1_has_a_row_per_method_and_a_finite_column_per_building(table):
    rows = _read_csv(table / "table1.csv")
    assert list(rows) == ALL_METHODS
    for method, row in rows.items():
        for building in BUILDINGS:
            assert math.isfinite(float(row[building])) and float(row[building]) >= 0, (method, building)
        assert math.isfinite(float(row["all"]))
    for method in ("orientnet", "orientnet_ekf"):  # predicted covariances give the σ shares
        shares = [float(rows[method][f"within_{k}sigma"]) for k in (1, 2, 3)]
        assert 0 <= shares[0] <= shares[1] <= shares[2] <= 1
    assert rows["api"]["within_1sigma"] == ""
    md = (table / "table1.md").read_text()
    assert "| building1 | building3 |" in md and "checkpoints orientnet" in md
    assert "orientnet_ekf_tuned tuned on held-out training trajectories" in md
    assert "orientnet_ekf_chosen tuned on held-out training trajectories" in md and "each variant at its best" in md
    for building in BUILDINGS:
        tuning = json.loads((table / building / "tuning.json").read_text())
        tuned, chosen = tuning["orientnet_ekf_tuned"], tuning["orientnet_ekf_chosen"]
        assert tuned["rmse"] == min(tuned["grid"].values()) and tuned["trajectories"]
        assert chosen["rmse"] == min(min(g.values()) for g in chosen["grid"].values()) <= tuned["rmse"]
        assert f"variant {chosen['variant']} (" in md
    for building in BUILDINGS:
        assert (table / building / "table1.md").is_file()
        assert (table / building / "orientation_error_cdf.png").is_file()
    assert (table / "orientation_error_cdf.png").read_bytes()[:4] == b"\x89PNG"
    common = _read_csv(table / "table1_heading_aligned.csv")  # the same alignment for every method
    assert list(common) == ALL_METHODS
    for building in BUILDINGS:
        assert float(common["api"][building]) == pytest.approx(float(rows["api"][building]))  # api: heading in both
        assert float(common["orientnet"][building]) != pytest.approx(float(rows["orientnet"][building]))
    diagnostics = json.loads((table / "orientnet_diagnostics.json").read_text())
    assert list(diagnostics) == BUILDINGS
    for building, d in diagnostics.items():  # the same test steps as Table 1's OrientNet row
        assert d["rmse"] == pytest.approx(float(rows["orientnet"][building]), rel=1e-6)
        assert all(math.isfinite(d[k]) and d[k] >= 0 for k in ("heading_rmse", "tilt_rmse", "rmse_reset"))
        oracle = d["oracle_sigma_ekf"]  # the chosen EKF with its own Σ is Table 1's row; then with the oracle Σ
        assert oracle["own_sigma_rmse"] == pytest.approx(float(rows["orientnet_ekf_chosen"][building]), rel=1e-6)
        assert oracle["variant"] == json.loads((table / building / "tuning.json").read_text())[
            "orientnet_ekf_chosen"]["variant"]
        assert math.isfinite(oracle["oracle_rmse"]) and math.isfinite(oracle["oracle_retuned"]["rmse"])
    md = (table / "orientnet_diagnostics.md").read_text()
    assert "| Spearman(σ, error) |" in md and "Σ replaced by the true error (oracle): RMSE (rad) |" in md


def test_cross_building_table(table):
    rows = _read_csv(table / "cross_building.csv")
    table1_rows = _read_csv(table / "table1.csv")
    for method in LEARNED:
        for train in BUILDINGS:
            row = rows[f"{method}, trained in {train}"]
            assert all(math.isfinite(float(row[test])) for test in BUILDINGS), (method, train)
            assert float(row[train]) == pytest.approx(float(table1_rows[method][train]))  # the diagonal
        assert (table / "cross_building" / "building1_on_building3" / "predictions" / method).is_dir()
    for method in ("madgwick", "vqf", "muse"):
        ref = rows[f"{method} (untrained, reference)"]
        assert [float(ref[b]) for b in BUILDINGS] == pytest.approx([float(table1_rows[method][b]) for b in BUILDINGS])
    assert list(rows)[:len(LEARNED) * len(BUILDINGS)] == [f"{m}, trained in {b}" for m in LEARNED for b in BUILDINGS]


@pytest.mark.slow  # 35-40 s: a Table 1 with the opt-in Σ-model row (fits the Σ model per building)
def test_an_opt_in_method_runs_only_when_named(sweeps, tmp_path):
    """``orientnet_ekf_sigma_model`` (``opt_in: true``) is not a row of ``methods: all`` (the ``table``
    fixture) but runs when named with ``--methods``: the same EKF choice, on the re-predicted Σ fitted first."""
    assert "orientnet_ekf_sigma_model" not in _read_csv(Path(sweeps / "table" / "table1.csv"))
    out = tmp_path / "named"
    assert table1_main(["--orientnet-runs", str(sweeps / "orientnet"), "--methods",
                        "vqf,orientnet_ekf_chosen,orientnet_ekf_sigma_model", "--no-wandb", "--out", str(out)]) == 0
    rows = _read_csv(out / "table1.csv")
    assert list(rows) == ["vqf", "orientnet_ekf_chosen", "orientnet_ekf_sigma_model"]
    assert all(math.isfinite(float(rows["orientnet_ekf_sigma_model"][b])) for b in BUILDINGS)
    for building in BUILDINGS:
        tuning = json.loads((out / building / "tuning.json").read_text())
        modelled, chosen = tuning["orientnet_ekf_sigma_model"], tuning["orientnet_ekf_chosen"]
        assert set(modelled["variants"]) == set(chosen["variants"]) and modelled["trajectories"] == chosen["trajectories"]
        assert set(modelled["sigma_model"]["weights"]) == {"tilt", "heading"}


def test_cross_building_reuses_each_columns_tuned_methods(sweeps, tmp_path, monkeypatch):
    """The cross-building table runs each column's methods as Table 1 tuned them: tuning happens once
    per column (in Table 1), not again for the cross-building runs."""
    from idol_lightning.evaluation.tables import orientation as orientation_tables

    tuned_for, tune = [], orientation_tables.tune_methods
    monkeypatch.setattr(orientation_tables, "tune_methods", lambda methods, validation, label, out_dir=None: (
        tuned_for.append(label), tune(methods, validation, label, out_dir))[1])
    spec = {**load_spec(TABLE1_SPEC), "methods": ["vqf", "orientnet_ekf_tuned"]}
    result = run_table(spec, tmp_path / "t", orientnet_runs=[sweeps / "orientnet"], cross_building=True, wandb=False)
    assert sorted(tuned_for) == BUILDINGS
    cross = result["cross_building"]["rows"]
    assert set(cross) == {"orientnet_ekf_tuned, trained in building1", "orientnet_ekf_tuned, trained in building3",
                          "vqf (untrained, reference)"}
    assert all(math.isfinite(v) for row in cross.values() for v in row.values())


# ------------------------------------------------------------------- prepared run folders


def _fake_run(folder: Path, overrides: list[str], checkpoint_src: Path | None = None) -> Path:
    """A run folder as train.py leaves it: resolved config.yaml, run_metadata.json, checkpoints/."""
    cfg = compose("train", overrides, folder)
    OmegaConf.resolve(cfg)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    (folder / "run_metadata.json").write_text(json.dumps({"seed": 42}))
    if checkpoint_src is not None:
        (folder / "checkpoints").mkdir()
        (folder / "checkpoints" / "last.ckpt").write_bytes(checkpoint_src.read_bytes())
    return folder


def test_run_label():
    assert run_label({"dataset": "idol", "buildings": [2]}) == "building2"
    assert run_label({"dataset": "idol", "buildings": [1, 3]}) == "building1+3"
    assert run_label({"dataset": "broad", "buildings": [None]}) == BROAD_LABEL
    assert run_label({"dataset": "broad", "buildings": [1]}) == BROAD_LABEL  # the building group's default leaks in


def test_best_checkpoint_is_the_newest_epoch_file_else_last(tmp_path):
    ckpt = tmp_path / "checkpoints"
    ckpt.mkdir()
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        best_checkpoint(tmp_path)
    (ckpt / "last.ckpt").write_bytes(b"x")
    assert best_checkpoint(tmp_path).name == "last.ckpt"
    for i, name in enumerate(["epoch_007.ckpt", "epoch_002.ckpt"]):  # epoch_002: a later run in the same folder
        (ckpt / name).write_bytes(b"x")
        os.utime(ckpt / name, (time.time() + i, time.time() + i))
    assert best_checkpoint(tmp_path).name == "epoch_002.ckpt"


def test_find_runs_skips_failed_and_rejects_wrong_kind_or_duplicates(tmp_path):
    ckpt = tmp_path / "src.ckpt"
    ckpt.write_bytes(b"x")
    sweep = tmp_path / "sweep"
    _fake_run(sweep / "0", ["+experiment=table1_orientnet", "building=b1"], ckpt)
    failed = _fake_run(sweep / "1", ["+experiment=table1_orientnet", "building=b2"], ckpt)
    (failed / "FAILED").write_text("Traceback ...")
    _fake_run(sweep / "2", ["+experiment=table1_orientnet", "building=b3"])  # killed before its first checkpoint
    (sweep / "0" / "wandb" / "files").mkdir(parents=True)
    (sweep / "0" / "wandb" / "files" / "config.yaml").write_text("{}")  # not a run folder
    runs, notes = find_runs([sweep], "orientnet")
    assert [r.label for r in runs] == ["building1"]
    assert len(notes) == 2 and "failed" in notes[0] and "no checkpoint" in notes[1]
    with pytest.raises(ValueError, match="trained orientnet"):
        find_runs([sweep], "brossard")
    _fake_run(tmp_path / "again", ["+experiment=table1_orientnet", "building=b1"], ckpt)
    with pytest.raises(ValueError, match="several orientnet runs for \\['building1'\\]"):
        find_runs([sweep, tmp_path / "again"], "orientnet")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no run folder"):
        find_runs([tmp_path / "empty"], "orientnet")


def test_runs_of_one_building_must_test_on_the_same_data(tmp_path, tiny_root):
    ckpt = tmp_path / "src.ckpt"
    ckpt.write_bytes(b"x")
    _fake_run(tmp_path / "on", ["+experiment=table1_orientnet", f"data.root={tiny_root}"], ckpt)
    _fake_run(tmp_path / "br", ["+experiment=table1_brossard", f"data.root={tiny_root}", "subjects=unknown"], ckpt)
    with pytest.raises(ValueError, match="data.test_splits differ"):
        run_table(load_spec(TABLE1_SPEC), tmp_path / "out", orientnet_runs=[tmp_path / "on"],
                  brossard_runs=[tmp_path / "br"], methods_cfg=load_methods_config(only=["gyro"]), wandb=False)


def test_a_failed_training_is_a_failed_column_and_exit_1(tmp_path, tiny_root, capsys):
    """A sweep whose building-3 training failed: Table 1 still has the column, written as failed
    (its pooled cells too, as they would leave it out), and the command exits 1 naming it."""
    ckpt = tmp_path / "src.ckpt"
    ckpt.write_bytes(b"x")  # gyro integration never reads it
    common = ["+experiment=table1_orientnet", f"data.root={tiny_root}", "subjects=unknown"]
    _fake_run(tmp_path / "sweep" / "0", [*common, "building=b1"], ckpt)
    failed = _fake_run(tmp_path / "sweep" / "1", [*common, "building=b3"], ckpt)
    (failed / "FAILED").write_text("Traceback ...")
    out = tmp_path / "out"
    assert table1_main(["--orientnet-runs", str(tmp_path / "sweep"), "--out", str(out), "--methods", "gyro",
                        "--no-wandb"]) == 1
    stderr = capsys.readouterr().err
    assert f"FAILED cell building3: orientnet run {failed} failed" in stderr
    md = (out / "table1.md").read_text()
    assert "| method | building1 | building3 | all |" in md
    gyro = next(line for line in md.splitlines() if line.startswith("| gyro |")).split(" | ")
    assert math.isfinite(float(gyro[1])) and gyro[2:5] == ["failed"] * 3
    assert f"Failed: building3: orientnet run {failed} failed" in md
    row = _read_csv(out / "table1.csv")["gyro"]
    assert math.isfinite(float(row["building1"])) and row["building3"] == row["all"] == ""


def test_load_methods_config_subset_and_typo():
    assert list(load_methods_config(only=["vqf", "api"])) == ["api", "vqf"]
    with pytest.raises(ValueError, match="no methods \\['vqff'\\]"):
        load_methods_config(only=["vqff"])


@pytest.mark.skipif(not BROAD.is_dir(), reason="BROAD data not available")
def test_broad_run_is_labelled_broad_with_attribution_and_no_api(tmp_path):
    fit = read_broad_root(BROAD, trials=["02"])
    samples = np.concatenate([t.mag for t in fit])
    ckpt = save_checkpoint(tmp_path / "orientnet.ckpt", fit_ellipsoid(samples[np.isfinite(samples).all(axis=1)]))
    run = _fake_run(tmp_path / "broad_run", ["+experiment=orientnet_broad", "data.fit_trials=[\"02\"]",
                                             "data.test_trials=[\"05\"]", "data.val_fraction=0"], ckpt)
    result = run_table(load_spec(TABLE1_SPEC), tmp_path / "out", orientnet_runs=[run],
                       methods_cfg=load_methods_config(only=["api", "gyro", "orientnet"]), wandb=False)
    assert list(result["rows"]) == ["gyro", "orientnet"]
    assert all(math.isfinite(r[BROAD_LABEL]) for r in result["rows"].values())
    md = (tmp_path / "out" / "table1.md").read_text()
    assert "| BROAD |" in md and BROAD_ATTRIBUTION in md and "api in BROAD" in md


def test_tables_and_figures_go_to_an_offline_wandb_run(tmp_path, monkeypatch):
    from idol_lightning.evaluation.tables import log_to_wandb

    (tmp_path / "table1.csv").write_text("method,building1\napi,0.1\norientnet,\n")
    (tmp_path / "building1").mkdir()
    shutil.copy(REPO / "docs" / "figures" / "api_error_cdf.png", tmp_path / "building1" / "cdf.png")
    monkeypatch.setenv("WANDB_MODE", "disabled")
    assert log_to_wandb(tmp_path, [tmp_path / "table1.csv"]) is None
    monkeypatch.setenv("WANDB_MODE", "offline")
    run_dir = log_to_wandb(tmp_path, [tmp_path / "table1.csv"], config={"x": 1})
    assert run_dir.name.startswith("offline-run-") and run_dir.parent == tmp_path / "wandb"
    assert list(run_dir.rglob("*.wandb")), "the offline run holds no data file"
    media = [p.name for p in run_dir.rglob("*") if p.is_file()]
    assert any(name.startswith("figures") or "cdf" in name for name in media), media


@pytest.mark.slow  # 42 s: trains one more run and makes the ablation table twice (EKF choice grid each time)
def test_ablation_rows_take_their_own_runs_beside_the_table1_runs(sweeps, table, tiny_root, tmp_path):
    """``runs: NAME`` rows (conf/tables/ablation_magnetometer.yaml as typed, ``only_columns:
    [building1]``): the magnetometer-off rows come from the run under ``orientnet_magnetometer_off/``
    beside the OrientNet runs; without that run they are failed cells named in stderr, exit 1.
    Table 1 (``methods: all``) leaves such rows out."""
    ablation = sweeps / "orientnet_magnetometer_off"
    _multirun(["+experiment=ablation_magnetometer_off", f"data.root={tiny_root}", "building=b1",
               "subjects=unknown", "trainer.max_epochs=1", "data.batch_size=8", "logger=csv",
               "~callbacks.progress_bar", "~callbacks.model_summary", "model.hidden_size=8", "model.head_width=8",
               f"hydra.sweep.dir={ablation}"], sweeps)

    def ablation_table(out: Path) -> subprocess.CompletedProcess:
        return subprocess.run([str(Path(sys.executable).parent / "idol-eval"), "table", "--spec",
                               "conf/tables/ablation_magnetometer.yaml", "--orientnet-runs", str(sweeps / "orientnet"),
                               "--out", str(out), "--no-wandb"], cwd=REPO, capture_output=True, text=True,
                              timeout=900, env={**os.environ, "WANDB_MODE": "disabled"})

    proc = ablation_table(tmp_path / "ablation")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    rows = _read_csv(tmp_path / "ablation" / "ablation_magnetometer.csv")
    assert list(rows["orientnet"]) == ["building1"]  # only_columns: building 3's runs are not read
    on, off = float(rows["orientnet"]["building1"]), float(rows["orientnet_magnetometer_off"]["building1"])
    assert math.isfinite(on) and math.isfinite(off) and on != off
    assert "orientnet_magnetometer_off" not in _read_csv(table / "table1.csv")

    shutil.move(str(ablation), str(tmp_path / "moved"))
    proc = ablation_table(tmp_path / "without")
    assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"building1/orientnet_magnetometer_off: no orientnet run of building1 under {ablation}" in proc.stderr
    without = _read_csv(tmp_path / "without" / "ablation_magnetometer.csv")
    assert without.get("orientnet_magnetometer_off", {}).get("building1", "") == ""  # never a number
    assert math.isfinite(float(without["orientnet"]["building1"]))


def test_tuning_set_keeps_the_first_trajectories_up_to_the_minutes_given():
    from types import SimpleNamespace

    from idol_lightning.evaluation.tables import tuning_set

    trajs = [SimpleNamespace(t=np.arange(0.0, 600.01, 0.01), name=i) for i in range(5)]  # 10 min each
    assert tuning_set(trajs, None) == trajs
    assert [t.name for t in tuning_set(trajs, 20)] == [0, 1]
    assert [t.name for t in tuning_set(trajs, 25)] == [0, 1, 2]  # the one that crosses the limit is kept
    assert tuning_set(trajs, 0) == []
    assert load_spec(TABLE1_SPEC)["tuning_minutes"] is None  # every validation trajectory


@pytest.mark.slow  # 49 s beside two trainings: trains two more runs, then the EKF choice grid per building
def test_the_ensemble_ablation_takes_its_second_networks_from_orientnet_seed1(sweeps, tiny_root, tmp_path):
    """conf/tables/ablation_ensemble.yaml as typed: the ensemble rows of each building pair its
    OrientNet run with the run of the same building under ``orientnet_seed1/`` beside it (``seed=1``,
    as make ablation-ensemble trains it); the ensemble differs from either network alone."""
    _multirun(["+experiment=table1_orientnet", "seed=1", f"data.root={tiny_root}", "building=b1,b3",
               "subjects=unknown", "trainer.max_epochs=1", "data.batch_size=8", "logger=csv",
               "~callbacks.progress_bar", "~callbacks.model_summary", "model.hidden_size=8", "model.head_width=8",
               f"hydra.sweep.dir={sweeps / 'orientnet_seed1'}"], sweeps)
    try:
        proc = subprocess.run([str(Path(sys.executable).parent / "idol-eval"), "table", "--spec",
                               "conf/tables/ablation_ensemble.yaml", "--orientnet-runs", str(sweeps / "orientnet"),
                               "--methods", "orientnet,orientnet_ensemble,orientnet_ekf_chosen_ensemble",
                               "--out", str(tmp_path / "ensemble"), "--no-wandb"], cwd=REPO, capture_output=True,
                              text=True, timeout=900, env={**os.environ, "WANDB_MODE": "disabled"})
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        rows = _read_csv(tmp_path / "ensemble" / "ablation_ensemble.csv")
        assert list(rows) == ["orientnet", "orientnet_ensemble", "orientnet_ekf_chosen_ensemble"]
        for building in BUILDINGS:
            values = [float(rows[m][building]) for m in rows]
            assert all(math.isfinite(v) for v in values), (building, values)
            assert values[1] != values[0], building  # two networks, not one counted twice
            tuning = json.loads((tmp_path / "ensemble" / building / "tuning.json").read_text())
            assert "variant" in tuning["orientnet_ekf_chosen_ensemble"], building
    finally:
        shutil.rmtree(sweeps / "orientnet_seed1")  # the module's other tests see the sweeps as before
