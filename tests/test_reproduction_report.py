"""REPORT.md from table outputs: our numbers beside the paper's, verdicts computed from the cells,
failed or missing cells never shown as numbers, the command's exit status."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from idol_lightning.evaluation.reproduction_report import (NOT_MEASURED, NOT_REPRODUCED, REPRODUCED, check_finding,
                                                           read_table, write_report)

SPEC = {"name": "tableX", "title": "Table X", "columns": [{"label": "known", "building": 1}],
        "methods": ["pdr", "ronin", "idol"], "metrics": ["ate", "t_rte"],
        "paper": {"idol": {"known": [4.0, 2.0]}, "pdr": {"known": [27.0, 16.0]}}}


def _table(tmp_path: Path, rows: list[str], failed: list[str] = ()) -> tuple[Path, Path]:
    spec, folder = tmp_path / "tableX.yaml", tmp_path / "out"
    spec.write_text(yaml.safe_dump(SPEC))
    folder.mkdir()
    (folder / "tableX.csv").write_text("method,known/ate,known/t_rte\n" + "\n".join(rows) + "\n")
    (folder / "tableX.md").write_text("# Table X\n\n" + "".join(f"- Failed: {f}\n" for f in failed))
    return spec, folder


def test_verdicts_follow_the_numbers(tmp_path):
    spec, folder = _table(tmp_path, ["pdr,27.0,20.0", "ronin,9.0,6.0", "idol,5.0,3.0"])
    table = read_table("tableX", spec, folder)
    assert table.paper["idol"] == {"known/ate": 4.0, "known/t_rte": 2.0}
    best = {"kind": "best", "row": "idol", "among": ["pdr", "ronin"], "cells": ["known/ate", "known/t_rte"]}
    assert check_finding(best, table)[0] == REPRODUCED
    verdict, evidence = check_finding({**best, "row": "ronin", "among": ["pdr", "idol"]}, table)
    assert verdict == NOT_REPRODUCED and "ranks 2/3" in evidence and "idol 5.00" in evidence
    assert check_finding({"kind": "worst", "row": "pdr", "among": ["ronin", "idol"], "cells": ["known/ate"]},
                         table)[0] == REPRODUCED
    assert check_finding({"kind": "rank", "rank": 2, "row": "ronin", "among": ["pdr", "idol"],
                          "cells": ["known/ate"]}, table)[0] == REPRODUCED
    assert check_finding({"kind": "less", "row": "idol", "than": ["pdr", "ronin"], "cells": ["known/ate"]},
                         table)[0] == REPRODUCED
    close = {"kind": "close", "row": "idol", "to": "ronin", "rel_tol": 0.3, "cells": ["known/ate"]}
    assert check_finding(close, table)[0] == NOT_REPRODUCED  # 5 vs 9: 44 % apart
    assert check_finding({**close, "rel_tol": 0.5}, table)[0] == REPRODUCED


def test_a_failed_cell_is_shown_failed_and_its_findings_not_measured(tmp_path):
    spec, folder = _table(tmp_path, ["pdr,27.0,20.0", "ronin,,", "idol,5.0,3.0"],
                          failed=["known/ronin: RuntimeError: the checkpoint is broken"])
    config = {"tables": [{"name": "tableX", "spec": str(spec), "dir": str(folder)}],
              "findings": [{"id": "F1", "claim": "idol best", "table": "tableX", "why": "a measured reason",
                            "check": {"kind": "best", "row": "idol", "among": ["pdr", "ronin"], "cells": ["known/ate"]}}]}
    result = write_report(config, "tiny", tmp_path / "report" / "REPORT.md", root=Path("/"))
    text = result["path"].read_text()
    assert result["verdicts"][0][1] == NOT_MEASURED and "ronin (all cells)" in result["verdicts"][0][2]
    assert "| ronin | failed | failed |" in text
    assert "5.00 (4.00, ×1.25)" in text  # ours, the paper's and the ratio
    assert "a measured reason" in text and result["incomplete"] == ["tableX"]


def test_every_cell_is_listed_with_its_status_epochs_and_training_time(tmp_path):
    from idol_lightning.runs import write_status

    spec, folder = _table(tmp_path, ["pdr,27.0,20.0", "ronin,9.0,6.0", "idol,5.0,3.0"])
    write_status(tmp_path / "cells/done", "completed", training_s=5400.0, wall_s=5500.0)
    write_status(tmp_path / "cells/training", "running", epoch=7, max_epochs=20, training_s=1800.0)
    write_status(tmp_path / "cells/stopped", "failed", error="stopped by SIGTERM", wall_s=600.0)
    config = {"tables": [{"name": "tableX", "spec": str(spec), "dir": str(folder)}]}
    cells = ["cells/done", "cells/training", "cells/stopped", "cells/absent"]
    text = write_report(config, "paper", tmp_path / "report" / "REPORT_paper.md", root=tmp_path,
                        cells=[Path(c) for c in cells])["path"].read_text()
    assert "1 of 4 cells completed; training time so far 2.17 h" in text  # (5400 + 1800 + 600) s
    rows = {line.split(" | ")[0].strip("| `"): line.split(" | ")[1:4] for line in text.splitlines()
            if line.startswith("| `cells/")}
    assert rows["cells/done"] == ["completed", "–", "90.0"]
    assert rows["cells/training"] == ["running", "7 / 20", "30.0"]
    assert rows["cells/stopped"] == ["failed", "–", "10.0"] and "stopped by SIGTERM" in text
    assert rows["cells/absent"] == ["not started", "–", "–"]


def test_report_command_exits_1_on_a_missing_table_and_2_on_a_bad_config(tmp_path):
    spec, folder = _table(tmp_path, ["pdr,27.0,20.0", "ronin,9.0,6.0", "idol,5.0,3.0"])
    config = tmp_path / "report.yaml"
    config.write_text(yaml.safe_dump({"tables": [{"name": "tableX", "spec": str(spec), "dir": str(folder)},
                                                 {"name": "tableY", "spec": str(spec), "dir": str(tmp_path / "none")}]}))
    run = lambda *a: subprocess.run([sys.executable, "-m", "idol_lightning.cli.report", *a],  # noqa: E731
                                    capture_output=True, text=True, timeout=120)
    proc = run("--config", str(config), "--out", str(tmp_path / "R.md"))
    assert proc.returncode == 1 and "incomplete tables: tableY" in proc.stderr
    assert "Not made: no `tableY.csv`" in (tmp_path / "R.md").read_text()
    proc = run("--config", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "R.md"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "nope.yaml" in proc.stderr


@pytest.mark.slow
def test_make_reproduce_tiny_writes_a_report_with_every_table_measured(tmp_path):
    """`make reproduce PRESET=tiny` as typed, in a copy of the committed project: every training, every
    table, then REPORT.md with Tables 1–4 and the curriculum ablation measured (exit 0); run again,
    it trains nothing."""
    import os

    from test_position_tables import _project_copy

    project = _project_copy(tmp_path / "project")
    env = {**os.environ, "WANDB_MODE": "disabled"}
    proc = subprocess.run(["make", "reproduce", "PRESET=tiny"], cwd=project, env=env, capture_output=True,
                          text=True, timeout=5400)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    report = (project / "outputs/report/tiny/REPORT.md").read_text()
    for title in ("Table 1", "Table 2", "Table 3", "Table 4", "Curriculum ablation"):
        assert f"### {title}" in report, title
    assert "| failed" not in report and "missing" not in report and "Not made" not in report
    assert (project / "outputs/report/tiny/wall_times.jsonl").read_text().count("seconds") >= 6
    again = subprocess.run(["make", "reproduce", "PRESET=tiny"], cwd=project, env=env, capture_output=True,
                           text=True, timeout=1800)
    assert again.returncode == 0 and "train.py" not in again.stdout
