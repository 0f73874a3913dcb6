"""The Makefile's dependency graph, run for real with a stub interpreter: ``make -j2 reproduce-tables``
trains every cell exactly once (never two processes on one run folder), makes each table after the cells
it reads, trains IONet only where a table reads it, and on a second call trains nothing; ``FORCE=1``
retrains each cell once more, not once per table that reads it.

The stub stands in for ``.venv/bin/python`` (``PY=...``, as a user could pass another interpreter): it
logs each call, marks a ``train.py`` run folder completed and writes each table's ``--out`` CSV.
"""
from __future__ import annotations

import os
import re
import subprocess
from collections import Counter
from pathlib import Path

import pytest

from test_position_tables import _project_copy

STUB = r"""#!/usr/bin/env bash
# Stub python: log the call; train.py marks its run folder completed; a table CLI writes <out>/<name>.csv.
echo "$$ start $*" >> "$STUB_LOG"
sleep 0.2
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
  a=${args[$i]}
  case $a in
    hydra.run.dir=*) d=${a#hydra.run.dir=}; mkdir -p "$d"; echo '{"state": "completed"}' > "$d/status.json" ;;
    --out) out=${args[$((i + 1))]} ;;
    --spec) spec=${args[$((i + 1))]} ;;
  esac
done
if [ -n "$out" ]; then
  mkdir -p "$out"
  if [ -n "$spec" ]; then name=$(basename "$spec" .yaml); else name=table1; fi
  touch "$out/$name.csv"
fi
echo "$$ end" >> "$STUB_LOG"
"""


def _make(project: Path, log: Path, *args: str) -> subprocess.CompletedProcess:
    stub = project / "stub-python"
    env = {**os.environ, "STUB_LOG": str(log), "MAKEFLAGS": ""}
    return subprocess.run(["make", "--no-print-directory", *args, f"PY={stub}", "PRESET=tiny"], cwd=project,
                          env=env, capture_output=True, text=True, timeout=300)


def _calls(log: Path) -> list[str]:
    """The stub's calls in start order (the ``start`` lines, pid stripped)."""
    return [line.split(" start ", 1)[1] for line in log.read_text().splitlines() if " start " in line]


def _trained_folders(calls: list[str]) -> list[str]:
    return [re.search(r"hydra\.run\.dir=(\S+)", c).group(1) for c in calls if c.startswith("train.py")]


@pytest.fixture
def project(tmp_path):
    project = _project_copy(tmp_path / "project")
    stub = project / "stub-python"
    stub.write_text(STUB)
    stub.chmod(0o755)
    return project


def test_reproduce_trains_every_cell_once_and_each_table_after_its_cells(project, tmp_path):
    log = tmp_path / "calls.log"
    proc = _make(project, log, "-j2", "reproduce-tables")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    calls = _calls(log)
    folders = _trained_folders(calls)
    twice = [f for f, n in Counter(folders).items() if n > 1]
    assert not twice, f"trained more than once: {twice}"
    pos, t1 = "outputs/position/tiny", "outputs/table1/tiny"
    expected = ({f"{t1}/{kind}/b{b}" for kind in ("orientnet", "brossard") for b in (1, 2, 3)}
                | {f"{t1}/orientnet_magnetometer_off/b1", f"{t1}/orientnet_tbptt/b1"}
                | {f"{pos}/{m}/b{b}" for m in ("idol", "ronin_lstm", "ronin_tcn", "ronin_resnet", "tlio")
                   for b in (1, 2, 3)}
                | {f"{pos}/ionet/b1", f"{pos}/idol_fixed_length/b1"}
                | {f"{pos}/idol_joint/b{b}" for b in (1, 2, 3)})
    assert set(folders) == expected, (sorted(set(folders) - expected), sorted(expected - set(folders)))

    # Each table command starts after every cell it reads has ended (two jobs ran at once).
    lines = log.read_text().splitlines()
    ended = {}
    starts = {}
    for n, line in enumerate(lines):
        pid, what, *rest = line.split(" ", 2)
        if what == "start":
            starts[pid] = (n, rest[0])
        else:
            ended[starts[pid][1]] = n
    table2_start = next(n for n, c in starts.values() if "conf/tables/table2.yaml" in c)
    for model in ("idol", "ionet", "ronin_lstm", "ronin_tcn", "ronin_resnet", "tlio", "idol_joint"):
        cell = next(c for c in ended if c.startswith("train.py") and f"hydra.run.dir={pos}/{model}/b1" in c)
        assert ended[cell] < table2_start, f"table2 started before {model}/b1 ended"
    # Each joint fine-tuning cell starts after the cells it starts from and Table 1 (its EKF record) have ended.
    table1_end = next(ended[c] for c in ended
                      if c.startswith("-m idol_lightning.cli.evaluate table1 ") and "--brossard-runs" in c)
    for b in (1, 2, 3):
        joint = next(n for n, c in starts.values() if f"hydra.run.dir={pos}/idol_joint/b{b}" in c)
        for before in (f"{pos}/idol/b{b}", f"{t1}/orientnet/b{b}"):
            cell = next(c for c in ended if c.startswith("train.py") and f"hydra.run.dir={before} " in c)
            assert ended[cell] < joint, f"idol_joint/b{b} started before {before} ended"
        assert table1_end < joint, f"idol_joint/b{b} started before Table 1 was made"
    tables = [c for c in calls if not c.startswith("train.py")]
    assert len(tables) == 8, tables  # Tables 1–4, the three ablations (tbptt: table + diagnostics), once each
    times = (project / "outputs/report/tiny/wall_times.jsonl").read_text()
    assert times.count('"seconds"') == 7, times

    log.unlink()
    again = _make(project, log, "-j2", "reproduce-tables")
    assert again.returncode == 0 and not log.exists(), (again.stdout[-2000:], log.read_text() if log.exists() else "")


def test_make_n_lists_the_joint_cells_after_their_prerequisites(project):
    """``make -n reproduce-tables PRESET=mini`` (the plan, nothing run): each building's joint fine-tuning cell
    is listed after that building's IDOL position cell and Table-1 OrientNet cell and after Table 1's
    evaluation (whose tuning.json it reads), before Tables 2-3, with the checkpoints and EKF record it
    starts from and mini's budget; at paper scale it trains the experiment as written. A dry run writes
    nothing (no wall times)."""
    def plan(preset: str) -> list[str]:
        proc = subprocess.run(["make", "--no-print-directory", "-n", "reproduce-tables", f"PRESET={preset}"],
                              cwd=project, env={**os.environ, "MAKEFLAGS": ""}, capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        return proc.stdout.splitlines()

    lines = plan("mini")
    pos, t1 = "outputs/position/mini", "outputs/table1/mini"

    def first(text: str) -> int:
        return next(n for n, line in enumerate(lines) if text in line)

    for b in (1, 2, 3):
        joint = first(f"hydra.run.dir={pos}/idol_joint/b{b} ")
        assert first(f"hydra.run.dir={pos}/idol/b{b} ") < joint and first(f"hydra.run.dir={t1}/orientnet/b{b} ") < joint
        assert first("idol_lightning.cli.evaluate table1 ") < joint < first("conf/tables/table3.yaml")
        for override in ("+experiment=idol_joint", f"building=b{b}", "subjects=all",
                         f"task.position_checkpoint={pos}/idol/b{b}/checkpoints/last.ckpt",
                         f"'task.orientation_checkpoint=${{idol.best_checkpoint:{t1}/orientnet/b{b}}}'",
                         "task.ekf=bias_gated", f"task.ekf_record={t1}/building{b}/tuning.json",
                         "data.stride=2000", "trainer.max_epochs=1"):
            assert f" {override} " in lines[joint], (override, lines[joint][:600])
    assert first(f"hydra.run.dir={pos}/idol_joint/b1 ") < first("conf/tables/table2.yaml")
    assert not (project / "outputs").exists()
    paper = next(line for line in plan("paper") if "hydra.run.dir=outputs/position/paper/idol_joint/b1 " in line)
    assert "data.stride=" not in paper and "trainer.max_epochs=" not in paper


def test_force_retrains_each_cell_once_not_once_per_table(project, tmp_path):
    log = tmp_path / "calls.log"
    assert _make(project, log, "-j2", "reproduce-tables").returncode == 0
    first = len(_trained_folders(_calls(log)))
    log.unlink()
    proc = _make(project, log, "-j2", "reproduce-tables", "FORCE=1")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    folders = _trained_folders(_calls(log))
    assert len(folders) == first == len(set(folders))


def test_a_failed_cell_stops_its_tables_but_not_the_others(project, tmp_path):
    """``make -k``, as make reproduce runs it: a cell that fails leaves the tables that read it unmade and
    the exit status non-zero, while independent tables are still made."""
    log = tmp_path / "calls.log"
    stub = project / "stub-python"
    stub.write_text(stub.read_text().replace('echo "$$ start $*" >> "$STUB_LOG"',
                                             'echo "$$ start $*" >> "$STUB_LOG"\n'
                                             'case "$*" in *ionet/b1*) echo "$$ end" >> "$STUB_LOG"; exit 3 ;; esac'))
    proc = _make(project, log, "-k", "-j2", "reproduce-tables")
    assert proc.returncode != 0
    assert not (project / "outputs/position/tiny/table2/table2.csv").exists()
    for made in ("outputs/table1/tiny/table1.csv", "outputs/position/tiny/table3/table3.csv",
                 "outputs/position/tiny/table4/table4.csv"):
        assert (project / made).exists(), made


def test_the_ensemble_ablation_trains_a_second_seed_of_every_building_then_its_table(project, tmp_path):
    """``make ablation-ensemble``: Table 1's OrientNet cells and the same with ``seed=1`` under
    ``orientnet_seed1/`` (each once), then the ensemble table, reading the Table-1 runs beside them."""
    log = tmp_path / "calls.log"
    proc = _make(project, log, "-j2", "ablation-ensemble")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    calls = _calls(log)
    t1 = "outputs/table1/tiny"
    assert sorted(_trained_folders(calls)) == sorted(f"{t1}/{kind}/b{b}" for kind in ("orientnet", "orientnet_seed1")
                                                     for b in (1, 2, 3))
    assert all(" seed=1 " in c for c in calls if f"hydra.run.dir={t1}/orientnet_seed1/" in c)
    (table,) = [c for c in calls if not c.startswith("train.py")]
    assert "conf/tables/ablation_ensemble.yaml" in table and f"--orientnet-runs {t1}/orientnet " in table
    assert calls[-1] == table  # after every cell


def test_nexus5_trains_the_real_phone_run_once_then_its_table(project, tmp_path):
    """``make nexus5``: the OrientNet cell on ``TYREX_ROOT``'s recordings (per-recording calibration, the
    phone's frame, the site field of docs/real_phones.md; no simulator preset), then the table of
    conf/tables/nexus5.yaml on that run; a second call only remakes the table. Without the recordings
    make stops, naming the folder, before any training."""
    log = tmp_path / "calls.log"
    root = tmp_path / "tyrex"
    (root / "building1" / "train").mkdir(parents=True)
    proc = _make(project, log, "-j2", "nexus5", f"TYREX_ROOT={root}")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    calls = _calls(log)
    assert _trained_folders(calls) == ["outputs/nexus5/orientnet_scratch"]
    train = calls[0].split()
    for override in ("+experiment=table1_orientnet", "data=idol", f"data.root={root}", "data.reader.extrinsic=identity",
                     "data.calibration=recording", "data.recording_calibration.site_field_uT=42.1",
                     "data.recording_calibration.site_inclination_deg=58.4", "trainer.max_epochs=100"):
        assert override in train, (override, train)
    assert not any(a.startswith("data.simulate.") for a in train)
    (table,) = calls[1:]
    assert ("--spec conf/tables/nexus5.yaml --orientnet-runs outputs/nexus5/orientnet_scratch "
            "--out outputs/nexus5/table") in table
    log.unlink()
    assert _make(project, log, "nexus5", f"TYREX_ROOT={root}").returncode == 0
    assert [c for c in _calls(log) if c.startswith("train.py")] == []

    log.unlink()
    missing = _make(project, log, "nexus5", f"TYREX_ROOT={tmp_path / 'absent'}")
    assert missing.returncode != 0 and f"no Tyrex Nexus 5 recordings at {tmp_path / 'absent'}" in missing.stderr
    assert not log.exists()
