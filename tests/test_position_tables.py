"""Position tables end to end: a real position run on `tiny`, then the table command as a user runs it."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from test_train_loop import _run

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def position_run(tiny_root, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("position") / "idol"
    _run("train.py", ["+experiment=idol_position", f"data.root={tiny_root}", "subjects=all", "trainer.max_epochs=1",
                      "logger=csv", "data.batch_size=16", "callbacks.curriculum.end=300",
                      "callbacks.curriculum.duration=1", f"hydra.run.dir={out}"], out.parent)
    return out


def _table(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "idol_lightning.cli.tables", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=600, env={**os.environ, "OMP_NUM_THREADS": "1", "WANDB_MODE": "disabled"})


def test_table2_spec_runs_every_method_and_writes_figures(position_run, tmp_path):
    spec = tmp_path / "t2.yaml"
    table2 = OmegaConf.load(REPO / "conf/tables/table2.yaml")
    table2.methods = ["pdr", "idol_api", "idol_ground_truth"]  # the methods with no run but IDOL's
    OmegaConf.save(table2, spec)
    out = tmp_path / "out"
    proc = _table(["--spec", str(spec), "--position-runs", str(position_run.parent), "--out", str(out)], tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = (out / "table2.md").read_text().splitlines()
    rows = {line.split("|")[1].strip(): line for line in lines if line.startswith("| ") and "method" not in line}
    assert set(rows) == {"pdr", "idol_api", "idol_ground_truth"}
    assert "failed" not in "\n".join(rows.values())
    assert "(26.98)" in rows["pdr"]  # the paper's number beside ours
    for name in ("known_trajectories.png", "known_position_error.png", "unknown_ate_cdf.png", "table2.csv"):
        assert (out / name).is_file(), name
    assert sorted((out / "known" / "predictions" / "idol_api").rglob("*.feather"))


def test_a_column_without_its_run_is_a_failed_cell_and_a_nonzero_exit(position_run, tmp_path):
    out = tmp_path / "out"
    proc = _table(["--spec", str(REPO / "conf/tables/table3.yaml"), "--position-runs", str(position_run.parent),
                   "--out", str(out)], tmp_path)
    assert proc.returncode == 1
    assert "FAILED cell building2" in proc.stderr and "FAILED cell building3" in proc.stderr
    table = (out / "table3.md").read_text()
    assert "failed" in table


def test_a_position_table_evaluates_on_the_commands_torch_threads(tmp_path, monkeypatch):
    """Position specs name no torch_threads: the table takes IDOL_TORCH_THREADS (default 1) like
    every command, so under make -j it does not fight the trainings beside it for the cores."""
    import torch

    from idol_lightning.evaluation.tables import load_spec, run_table

    before = torch.get_num_threads()
    monkeypatch.delenv("IDOL_TORCH_THREADS", raising=False)
    try:
        torch.set_num_threads(2)
        result = run_table(load_spec(REPO / "conf/tables/table2.yaml"), tmp_path / "out",
                           position_runs=tmp_path / "no_runs", wandb=False)
        assert torch.get_num_threads() == 1
        assert result["failed"]  # no runs: every column failed, the threads set before
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("table", ["table2", "table3"])
def test_tables_2_and_3_have_the_joint_fine_tuning_row(table):
    """The ``idol_joint`` row of Tables 2-3 resolves: the spec names it after the two-stage pipeline it
    starts from, the position methods config makes it a JointMethod that needs a position checkpoint,
    found under ``<position runs>/idol_joint/`` (where make's ``cell/<POS>/idol_joint/b<k>`` trains it),
    and the paper's number beside it is the paper's IDOL (its end-to-end model)."""
    import hydra

    from idol_lightning.evaluation.tables.spec import checkpoint_kind, load_spec, methods_config_path
    from idol_lightning.methods.position.joint import JointMethod
    from idol_lightning.runs import POSITION, load_methods_config

    spec = load_spec(REPO / f"conf/tables/{table}.yaml")
    assert spec["methods"].index("idol_learned") < spec["methods"].index("idol_joint")
    node = load_methods_config(methods_config_path(spec), only=["idol_joint"])["idol_joint"]
    assert hydra.utils.get_class(node["_target_"]) is JointMethod
    assert node["runs"] == "idol_joint" and checkpoint_kind(node) == POSITION
    assert spec["paper"]["idol_joint"] == spec["paper"]["idol_learned"]


def test_a_missing_spec_is_one_line_and_exit_2(tmp_path):
    proc = _table(["--spec", str(tmp_path / "nope.yaml"), "--position-runs", str(tmp_path), "--out", str(tmp_path)],
                  tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "nope.yaml" in proc.stderr


def _project_copy(dest: Path) -> Path:
    """The committed project (``git ls-files``, mtimes kept) with this checkout's ``.venv`` linked in,
    so ``make`` runs exactly as in a fresh clone without reinstalling."""
    import shutil

    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    for name in files:
        target = dest / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, target)
    (dest / ".venv").symlink_to(REPO / ".venv")
    return dest


@pytest.mark.slow
def test_make_table2_tiny_end_to_end(tmp_path):
    """`make table2 PRESET=tiny` as typed: trains the OrientNet and position runs, then writes Table 2
    with every cell measured; a second call reuses the runs."""
    project = _project_copy(tmp_path / "project")
    env = {**os.environ, "WANDB_MODE": "disabled"}
    proc = subprocess.run(["make", "table2", "PRESET=tiny"], cwd=project, env=env, capture_output=True, text=True,
                          timeout=3600)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    table = (project / "outputs/position/tiny/table2/table2.md").read_text()
    assert "failed" not in table and "idol_learned" in table
    again = subprocess.run(["make", "table2", "PRESET=tiny"], cwd=project, env=env, capture_output=True, text=True,
                           timeout=1200)
    assert again.returncode == 0 and "train.py" not in again.stdout


def test_methods_named_on_the_command_line_select_rows_and_add_opt_in_ones():
    """``--methods``: the spec's rows named keep the spec's order; a named method the spec does not
    list (an opt-in row) is added, never dropped; with ``methods: all``, the config's order."""
    from idol_lightning.evaluation.tables.dispatch import selected_rows

    cfg = {"api": {}, "vqf": {}, "orientnet": {}, "orientnet_ekf_chosen_accel": {"opt_in": True}}
    assert selected_rows(["api", "vqf", "orientnet"], cfg, ["orientnet_ekf_chosen_accel", "orientnet", "api"]) == [
        "api", "orientnet", "orientnet_ekf_chosen_accel"]
    assert selected_rows("all", cfg, ["orientnet_ekf_chosen_accel", "api"]) == ["api", "orientnet_ekf_chosen_accel"]
