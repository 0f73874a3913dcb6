"""A position table's groups: each group of trajectories (by recording name) rescored with every metric
of the spec, pooled over the group's steps as the column pools over all of its own; the real-phone
position spec loads with its carrying-mode groups; the stationary reference that gives a small room's
table its scale."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.evaluation.predictions import prediction_path, write_prediction
from idol_lightning.evaluation.scorer import score
from idol_lightning.evaluation.tables import load_spec
from idol_lightning.evaluation.tables.groups import position_group_cells
from idol_lightning.evaluation.tables.render import write_position_table
from idol_lightning.paths import CONFIG_DIR


def _walk(name: str, recording: str, seconds: float = 30.0) -> Trajectory:
    t = np.arange(0.0, seconds, 0.01)
    p = np.column_stack([1.2 * t, 0.5 * np.sin(0.3 * t), np.zeros_like(t)])  # m, walking along x
    zeros = np.zeros((len(t), 3))
    meta = TrajectoryMeta(name=name, dataset="idol", source=Path(f"{name}.feather"), building=1, split="known",
                          recording=recording)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    return Trajectory(t=t, acc=zeros, gyr=zeros, mag=zeros, meta=meta, p_gt=p, q_gt=q)


SPEC = {"name": "t", "title": "T", "columns": [{"label": "known", "building": 1, "split": "known"}],
        "methods": ["m"], "metrics": ["ate", "d_rte"], "groups": {"Pocket": "Pocket", "Hand": "_(Texting|AR)$"}}


def test_each_group_is_scored_on_its_own_trajectories(tmp_path):
    trajectories = [_walk("building1/known/0", "A_Nexus5_Dist_FrontPocket"),
                    _walk("building1/known/1", "A_Nexus5_NoDist_Texting"),
                    _walk("building1/known/2", "B_Nexus5_NoDist_BackPocket"),
                    _walk("building1/known/3", "B_Nexus5_NoDist_Swinging")]  # in no group
    offsets = {"building1/known/0": 3.0, "building1/known/1": 1.0, "building1/known/2": 4.0, "building1/known/3": 9.0}
    pred = tmp_path / "pred"
    for traj in trajectories:  # a constant offset per file: its ATE is that offset
        write_prediction(prediction_path(pred, traj.meta.name), traj.t,
                         pos=traj.p_gt[:, :2] + np.array([offsets[traj.meta.name], 0.0]))
    result = score(trajectories, pred)
    cells, notes = position_group_cells("known", {"m": result}, trajectories, SPEC)
    # pooled over the group's steps (equal lengths): the RMS of the files' offsets
    assert cells["m"]["known/Pocket/ate"] == pytest.approx(math.sqrt((3.0**2 + 4.0**2) / 2))
    assert cells["m"]["known/Hand/ate"] == pytest.approx(1.0)
    assert cells["m"]["known/Hand/d_rte"] == pytest.approx(0.0, abs=1e-9)  # a constant offset does not drift
    assert "Pocket 2, Hand 1 of 4 files, 1 in none" in notes[0]
    empty, _ = position_group_cells("known", {"m": result}, trajectories, {**SPEC, "groups": {"Running": "_Running"}})
    assert math.isnan(empty["m"]["known/Running/ate"])

    rows = {"m": {"known/ate": result["summary"]["ate"], "known/d_rte": 0.0, **cells["m"]}}
    csv_header = (write_position_table(SPEC, rows, [], [], tmp_path / "table")["csv"]).read_text().splitlines()[0]
    assert csv_header == "method,known/ate,known/d_rte,known/Pocket/ate,known/Pocket/d_rte,known/Hand/ate,known/Hand/d_rte"


def test_the_real_phone_position_spec_groups_every_carrying_mode():
    spec = load_spec(Path(CONFIG_DIR) / "tables" / "nexus5_position.yaml")
    from idol_lightning.evaluation.tables.groups import recording_group

    group = recording_group(spec["groups"])
    meta = lambda motion: TrajectoryMeta(name="x", dataset="idol", source=Path("x"),  # noqa: E731
                                         recording=f"Jakob_Nexus5_NoDist_{motion}")
    assert {m: group(meta(m)) for m in ("RunningPocket", "RunningHand", "FrontPocket", "BackPocket", "Swinging",
                                        "Texting", "AR", "Phoning")} == {
        "RunningPocket": "Running", "RunningHand": "Running", "FrontPocket": "Pocket", "BackPocket": "Pocket",
        "Swinging": "Swinging", "Texting": "Hand", "AR": "Hand", "Phoning": "Hand"}


def test_the_stationary_reference_misses_the_whole_displacement(tmp_path):
    from idol_lightning.methods.position import StationaryMethod

    traj = _walk("building1/known/0", "A_Nexus5_NoDist_Texting")
    out = StationaryMethod()(traj)
    assert np.allclose(out.pos, traj.p_gt[0, :2])
    write_prediction(prediction_path(tmp_path, traj.meta.name), traj.t, pos=out.pos, q=out.q)
    summary = score([traj], tmp_path)["summary"]
    distance = np.linalg.norm(traj.p_gt[:, :2] - traj.p_gt[0, :2], axis=1)
    assert summary["ate"] == pytest.approx(np.sqrt(np.mean(distance**2)), rel=1e-9)  # the distance from the start
    assert summary["d_rte"] == pytest.approx(1.0, abs=0.05)  # a metre missed per metre walked (a near-straight path)
