"""The real-phone table (conf/tables/nexus5.yaml, ``make nexus5``): one column per test folder (spec
``test_splits``), Dist / NoDist groups from a pattern on the recording name (``groups``) and the Tyrex
README's fitted-yaw score (``fitted_yaw``), end to end on a tiny synthetic IDOL root whose test files carry
``_Dist_`` / ``_NoDist_`` sources; the spec against the real Tyrex folder where it is present; a run still
training is not evaluated."""
from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.idol_reader import IdolReaderConfig, read_idol_root
from idol_lightning.data.trajectory import TrajectoryMeta
from idol_lightning.evaluation.scorer import grouped_rmse, score_fitted_yaw
from idol_lightning.evaluation.tables import load_spec, run_table
from idol_lightning.evaluation.tables.groups import recording_group
from idol_lightning.paths import CONFIG_DIR
from idol_lightning.runs import RunNotFinished, best_checkpoint, find_runs, load_methods_config

pytestmark = pytest.mark.usefixtures("one_torch_thread")
REPO = Path(__file__).resolve().parents[1]
SPEC = CONFIG_DIR / "tables" / "nexus5.yaml"
TYREX_ROOT = Path(os.environ.get("TYREX_ROOT", REPO.parent / "shared" / "data" / "tyrex_nexus5"))
# The test files' recording names (metadata source): two per folder, one of each magnetic condition.
SOURCES = {"known": ["Anna_Nexus5_Dist_Texting", "Ben_Nexus5_NoDist_Swinging"],
           "unknown": ["Cleo_Nexus5_NoDist_AR", "Dan_Nexus5_Dist_Pocket"]}
FAST_METHODS = ["api", "vqf", "orientnet"]


@pytest.fixture(scope="module")
def dist_root(tiny_root, tmp_path_factory):
    """Building 1 of the tiny preset (seed 0) with a second known/ and unknown/ file from seed 1, every
    test file's metadata ``source`` a Tyrex-like recording name with ``_Dist_`` or ``_NoDist_``."""
    from idol_lightning.data.simulator import simulate_dataset

    base = tmp_path_factory.mktemp("nexus5")
    other = base / "seed1"
    simulate_dataset(other, preset="tiny", seed=1)
    root = base / "root"
    shutil.copytree(tiny_root / "building1", root / "building1")
    for split, sources in SOURCES.items():
        folder = root / "building1" / split
        shutil.copy2(other / "building1" / split / "0.feather", folder / "1.feather")
        meta = json.loads((folder / "metadata.json").read_text())
        meta["1"] = json.loads((other / "building1" / split / "metadata.json").read_text())["0"]
        for stem, source in zip(("0", "1"), sources):
            meta[stem]["source"] = source
        (folder / "metadata.json").write_text(json.dumps(meta, indent=2))
    return root


@pytest.fixture(scope="module")
def run_dir(dist_root, tmp_path_factory):
    """A tiny OrientNet trained on the root's train/ as make nexus5 trains it (per-recording calibration)."""
    run = tmp_path_factory.mktemp("runs") / "orientnet_scratch"
    env = {**os.environ, "WANDB_MODE": "disabled", "IDOL_ROOT": str(run.parent), "PYTHONHASHSEED": "0"}
    proc = subprocess.run([sys.executable, str(REPO / "train.py"), "+experiment=table1_orientnet",
                           f"data.root={dist_root}", "data.calibration=recording", "trainer.max_epochs=1",
                           "data.batch_size=8", "model.hidden_size=8", "model.head_width=8", "logger=csv",
                           "~callbacks.progress_bar", "~callbacks.model_summary", f"hydra.run.dir={run}"],
                          cwd=run.parent, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    return run


def _trajectories(root: Path, split: str):
    return read_idol_root(root, buildings=[1], splits=[split], cfg=IdolReaderConfig())


def _read_csv(path: Path) -> dict[str, dict[str, str]]:
    with path.open() as f:
        return {row.pop("method"): row for row in csv.DictReader(f)}


def test_the_spec_composes_into_columns_per_test_folder_with_groups_and_fitted_yaw():
    spec = load_spec(SPEC)
    assert spec["test_splits"] == ["known", "unknown"] and list(spec["groups"]) == ["NoDist", "Dist"]
    assert spec["fitted_yaw"] is True
    methods = load_methods_config(CONFIG_DIR / spec["methods_config"])
    assert set(spec["methods"]) <= set(methods)
    group = recording_group(spec["groups"])
    def meta(recording):
        return TrajectoryMeta("x", "idol", Path("x.feather"), recording=recording)

    assert group(meta("Jakob_Nexus5_NoDist_Texting")) == "NoDist"
    assert group(meta("Jakob_Nexus5_Dist_Texting")) == "Dist"
    assert group(meta("Jakob_Nexus5_Walking")) is None


@pytest.mark.parametrize("bad, message", [({"groups": {"all": "x"}}, "not a group name"),
                                          ({"groups": {"A": "("}}, "bad pattern"),
                                          ({"test_splits": "known"}, "test_splits is a list"),
                                          ({"fitted_yaw": "yes"}, "fitted_yaw is true or false")])
def test_bad_group_test_split_or_fitted_yaw_keys_name_the_spec(tmp_path, bad, message):
    from omegaconf import OmegaConf

    spec = {**OmegaConf.to_container(OmegaConf.load(SPEC)), **bad}
    path = tmp_path / "bad.yaml"
    path.write_text(OmegaConf.to_yaml(spec))
    with pytest.raises(ConfigError, match=message) as err:
        load_spec(path)
    assert str(path) in str(err.value)


def test_the_table_has_a_column_per_test_folder_with_groups_and_the_readme_score(dist_root, run_dir, tmp_path):
    """The spec's table on the tiny run, some of its rows: per test folder the project RMSE over all
    steps and per group, and the fitted-yaw score (mean over files, pooled, per group), each equal to
    the scorer's own functions on the prediction folders the table wrote."""
    out = tmp_path / "table"
    result = run_table(load_spec(SPEC), out, only=FAST_METHODS, orientnet_runs=[run_dir], wandb=False)
    assert result["failed"] == []
    rows = _read_csv(out / "nexus5.csv")
    assert list(rows) == FAST_METHODS
    group = recording_group(load_spec(SPEC)["groups"])
    for split in ("known", "unknown"):
        label = f"building1_{split}"
        trajectories = _trajectories(dist_root, split)
        assert sorted(t.meta.recording for t in trajectories) == sorted(SOURCES[split])
        for method in FAST_METHODS:
            preds = out / label / "predictions" / method
            row = {k: float(v) for k, v in rows[method].items()}
            rmse = grouped_rmse(trajectories, preds, align="none" if method == "orientnet" else "heading",
                                group=group)
            fitted = score_fitted_yaw(trajectories, preds, group=group)["groups"]
            assert row[label] == pytest.approx(rmse["all"], rel=1e-6)
            for g in ("NoDist", "Dist"):
                assert row[f"{label}/{g}"] == pytest.approx(rmse[g], rel=1e-6)
                assert row[f"{label}/{g}/fitted_yaw"] == pytest.approx(fitted[g]["mean"], rel=1e-6)
            assert row[f"{label}/fitted_yaw"] == pytest.approx(fitted["all"]["mean"], rel=1e-6)
            assert row[f"{label}/fitted_yaw_pooled"] == pytest.approx(fitted["all"]["pooled"], rel=1e-6)
            # one file per group: the group's fitted-yaw mean is that file's, and the all-files mean their mean
            assert row[f"{label}/fitted_yaw"] == pytest.approx(
                (row[f"{label}/NoDist/fitted_yaw"] + row[f"{label}/Dist/fitted_yaw"]) / 2, rel=1e-6)
    markdown = (out / "nexus5.md").read_text()
    header = next(line for line in markdown.splitlines() if line.startswith("| method"))
    assert "building1_known NoDist" in header and "building1_unknown Dist fitted yaw" in header
    assert "known/ in place of the run's test_splits ['known']" in markdown
    assert "NoDist 1, Dist 1 of 2 files" in markdown and "Fitted yaw: the Tyrex benchmark README" in markdown


def test_the_test_folders_can_be_given_on_the_command_line(run_dir, tmp_path, capsys):
    """``--test-splits unknown`` replaces the spec's folders (no copied run folder with another config)."""
    from idol_lightning.cli.tables import main

    out = tmp_path / "cli"
    assert main(["--spec", str(SPEC), "--orientnet-runs", str(run_dir), "--out", str(out), "--methods", "api",
                 "--test-splits", "unknown", "--no-wandb"]) == 0
    rows = _read_csv(out / "nexus5.csv")
    assert "building1_unknown/Dist" in rows["api"] and not any(k.startswith("building1_known") for k in rows["api"])
    assert main(["--spec", str(SPEC), "--orientnet-runs", str(run_dir), "--out", str(out), "--methods", "api",
                 "--test-splits", "a/b", "--no-wandb"]) == 2
    assert "--test-splits: test_splits is a list of test folders" in capsys.readouterr().err


def test_a_run_still_training_is_left_out_and_a_completed_one_gives_its_named_checkpoint(run_dir, tmp_path):
    """``status.json`` says ``running`` while train.py fits: no table evaluates that run; once completed
    it names the best checkpoint, taken even where a newer epoch file lies beside it."""
    status = json.loads((run_dir / "status.json").read_text())
    assert status["status"] == "completed" and Path(status["checkpoint"]).parent == run_dir / "checkpoints"
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    named = copy / "checkpoints" / Path(status["checkpoint"]).name
    (copy / "checkpoints" / "epoch_999.ckpt").write_bytes(named.read_bytes())  # newest by file time
    assert best_checkpoint(copy) == named  # the copied folder's own file, not the original's
    (copy / "status.json").write_text(json.dumps({"status": "running", "pid": 1}))
    with pytest.raises(RunNotFinished, match="says 'running'"):
        best_checkpoint(copy)
    runs, notes = find_runs([copy], "orientnet")
    assert runs == [] and "not finished" in notes[0]
    with pytest.raises(ConfigError, match="every run was left out"):
        run_table(load_spec(SPEC), tmp_path / "table", only=["api"], orientnet_runs=[copy], wandb=False)


@pytest.mark.skipif(not (TYREX_ROOT / "building1").is_dir(),
                    reason=f"Tyrex Nexus 5 data not at {TYREX_ROOT} (set TYREX_ROOT)")
def test_the_spec_fits_the_real_tyrex_folder():
    """Every known/ and unknown/ file of the real folder is in exactly one of the spec's groups (its
    trials' sources say Dist or NoDist), and both groups hold files in each folder."""
    spec = load_spec(SPEC)
    group = recording_group(spec["groups"])
    for split in spec["test_splits"]:
        meta = json.loads((TYREX_ROOT / "building1" / split / "metadata.json").read_text())
        sources = [entry["source"] for entry in meta.values()]
        groups = [group(TrajectoryMeta(stem, "idol", Path(f"{stem}.feather"), recording=src))
                  for stem, src in zip(meta, sources)]
        assert None not in groups, [s for s, g in zip(sources, groups) if g is None]
        assert all(sum(re.search(p, s) is not None for p in spec["groups"].values()) == 1 for s in sources)
        assert groups.count("NoDist") > 0 and groups.count("Dist") > 0
    assert {"known": 16, "unknown": 28} == {s: len(json.loads((TYREX_ROOT / "building1" / s / "metadata.json")
                                                                .read_text())) for s in spec["test_splits"]}



@pytest.mark.slow  # the EKF choice grid on each folder's column and four more filters
def test_every_row_of_the_spec_is_measured(run_dir, tmp_path):
    """The spec as make nexus5 runs it, every method: each cell of both folders finite."""
    out = tmp_path / "table"
    spec = load_spec(SPEC)
    result = run_table(spec, out, orientnet_runs=[run_dir], wandb=False)
    assert result["failed"] == []
    rows = _read_csv(out / "nexus5.csv")
    assert list(rows) == spec["methods"]
    keys = [f"building1_{s}{k}" for s in ("known", "unknown")
            for k in ("", "/NoDist", "/Dist", "/fitted_yaw", "/fitted_yaw_pooled", "/NoDist/fitted_yaw",
                      "/Dist/fitted_yaw")]
    assert list(next(iter(rows.values()))) == keys
    assert all(float(rows[m][k]) >= 0 for m in rows for k in keys), rows
