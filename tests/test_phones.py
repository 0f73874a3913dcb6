"""Per-subject phones in the simulator (idol_lightning/data/simulator/phones.py): the default output
unchanged, units reproducible from the seed and different between subjects, unseen models disjoint,
the other random streams untouched, and the options of ``simulate_dataset``, ``idol-data simulate``
and ``data.simulate.phones``."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.idol_layout import (
    API_ORIENT, GT_ORIENT, GT_POS, PHONE_ACC, PHONE_GYR, PHONE_MAG, RIG_ACC, RIG_GYR, TIMESTAMP,
)
from idol_lightning.data.simulator import SIMULATION_FILE, simulate_dataset
from idol_lightning.data.simulator.phones import (
    PHONE_MODELS, SEEN_MODELS, UNSEEN_MODELS, draw_phone, make_phones,
)
from idol_lightning.data.simulator.sensors import ImuErrorModel
from idol_lightning.data.simulator.subjects import KNOWN_SUBJECTS, N_SUBJECTS, UNKNOWN_SUBJECTS
from simulation_summary import mismatches, summarize

REPO = Path(__file__).resolve().parents[1]
#: :func:`simulation_summary.summarize` of ``simulate_dataset(root, "tiny", 0)`` measured with the simulator
#: of commit f01194e, before phones could be chosen (the committed results were measured on that output):
#: ``python tests/simulation_summary.py ROOT tests/reference/tiny_simulation_summary.json`` on a ROOT that
#: f01194e's simulator wrote (re-measure with that simulator, not with the code under test). Compared within
#: tolerances that hold across CPUs (``simulation_summary`` says which and why).
DEFAULT_TINY_SUMMARY = REPO / "tests" / "reference" / "tiny_simulation_summary.json"


@pytest.fixture(scope="module")
def unseen_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sim") / "tiny-unseen"
    simulate_dataset(root, preset="tiny", seed=0, phones="unseen")
    return root


def test_default_simulation_is_unchanged(tiny_root):
    """``tiny_root`` is ``simulate_dataset(root, "tiny", 0)``, i.e. ``phones="single"``."""
    assert mismatches(summarize(tiny_root), json.loads(DEFAULT_TINY_SUMMARY.read_text())) == []
    description = json.loads((tiny_root / SIMULATION_FILE).read_text())
    assert "phones" not in description and all("phone" not in r for r in description["recordings"].values())


def test_the_summary_catches_a_change_of_the_simulation(unseen_root):
    """The tolerances are no blind spot: ``unseen`` phones change only the phone readings (and the phone
    records of ``simulation.json``), and the comparison flags exactly those, in every file."""
    found = mismatches(summarize(unseen_root), json.loads(DEFAULT_TINY_SUMMARY.read_text()))
    feathers = sorted({line.split(" ")[0] for line in found if ".feather" in line})
    flagged = {(line.split(" ")[0], line.split(" ")[1].rstrip(":")) for line in found if ".feather" in line}
    phone_columns = {*PHONE_ACC, *PHONE_GYR, *PHONE_MAG, *API_ORIENT}
    assert len(feathers) == len(list(unseen_root.rglob("*.feather")))
    assert flagged == {(f, c) for f in feathers for c in phone_columns}
    assert [line for line in found if ".feather" not in line] == [
        "simulation.json: keys ['buildings', 'generator', 'phones', 'preset', 'recordings', 'seed'] "
        "instead of ['buildings', 'generator', 'preset', 'recordings', 'seed']"]


def test_units_are_reproducible_and_differ_between_subjects():
    phones = make_phones(0, "per_subject")
    again = make_phones(0, "per_subject")
    assert [p.to_dict() for p in phones] == [p.to_dict() for p in again]
    assert len(phones) == N_SUBJECTS
    hard_irons = np.array([p.magnetometer.hard_iron for p in phones])
    assert len(np.unique(hard_irons.round(6), axis=0)) == N_SUBJECTS  # every subject has a unit of its own
    assert len({p.model for p in phones}) >= 4  # models drawn from the 8
    assert not np.allclose(hard_irons, [p.magnetometer.hard_iron for p in make_phones(1, "per_subject")])
    single = make_phones(0, "single")
    assert len({id(p) for p in single}) == 1 and single[0].model == "single"


def test_unseen_subjects_carry_models_no_known_subject_carries(unseen_root):
    phones = make_phones(0, "unseen")
    known = {phones[s].model for s in KNOWN_SUBJECTS}
    unknown = {phones[s].model for s in UNKNOWN_SUBJECTS}
    assert known <= {m.name for m in SEEN_MODELS} and unknown <= {m.name for m in UNSEEN_MODELS}
    assert {m.name for m in SEEN_MODELS}.isdisjoint(m.name for m in UNSEEN_MODELS)
    assert len(SEEN_MODELS) + len(UNSEEN_MODELS) == len(PHONE_MODELS)
    # The written dataset says the same, recording by recording.
    description = json.loads((unseen_root / SIMULATION_FILE).read_text())
    assert description["phones"] == "unseen"
    models = {split: set() for split in ("train", "known", "unknown")}
    for name, record in description["recordings"].items():
        models[name.split("/")[1]].add(record["phone"]["model"])
        assert record["phone"]["model"] == phones[record["subject"]].model
    assert models["unknown"] and (models["train"] | models["known"]).isdisjoint(models["unknown"])


def test_phone_record_holds_the_model_and_the_units_parameters(unseen_root):
    description = json.loads((unseen_root / SIMULATION_FILE).read_text())
    record = description["recordings"]["building1/unknown/0"]
    phone = make_phones(0, "unseen")[record["subject"]]
    assert record["phone"] == json.loads(json.dumps(phone.to_dict()))
    assert set(record["phone"]) >= {"model", "recording_errors", "hard_iron_uT", "soft_iron", "gyro_bias_rad_s",
                                    "acc_bias_m_s2", "gyro_scale", "acc_scale", "mag_noise_uT"}
    # Each recording's hard iron is the unit's plus a few µT of drift (HARD_IRON_DRIFT).
    assert np.abs(np.subtract(record["hard_iron"], record["phone"]["hard_iron_uT"])).max() < 15.0


def test_phones_change_only_the_phone_readings(tiny_root, unseen_root):
    """Units come from their own random stream: motion, ground truth, timestamps and the rig's IMU
    are those of the single phone, the phone's readings (and its API estimate) are not."""
    for path in sorted((tiny_root / "building1").rglob("*.feather")):
        single, unseen = pd.read_feather(path), pd.read_feather(unseen_root / path.relative_to(tiny_root))
        same = [TIMESTAMP, *GT_ORIENT, *GT_POS, *RIG_ACC, *RIG_GYR]
        pd.testing.assert_frame_equal(single[same], unseen[same])
        for columns in (PHONE_ACC, PHONE_GYR, PHONE_MAG, API_ORIENT):
            assert not np.allclose(single[columns], unseen[columns]), columns


def test_a_unit_applies_its_biases_and_scale_errors():
    """Without per-recording errors, the readings are exactly ``true · (1 + scale) + bias``."""
    model = dataclasses.replace(PHONE_MODELS[-1], gyro_turn_on=0.0, gyro_bias_walk=0.0, gyro_noise=0.0,
                                acc_turn_on=0.0, acc_bias_walk=0.0, acc_noise=0.0)
    phone = draw_phone(model, np.random.default_rng(3))
    assert phone.recording_errors == ImuErrorModel(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    rng = np.random.default_rng(0)
    force, omega = rng.normal(0.0, 5.0, (50, 3)), rng.normal(0.0, 1.0, (50, 3))
    acc, gyr = phone.imu_readings(force, omega, np.random.default_rng(1))
    np.testing.assert_allclose(acc, force * (1 + phone.acc_scale) + phone.acc_bias)
    np.testing.assert_allclose(gyr, omega * (1 + phone.gyro_scale) + phone.gyro_bias)
    assert np.linalg.norm(phone.gyro_bias) > 0.01  # orbit-go: turn-on biases of several 0.01 rad/s


def test_bad_phone_mode_is_named(tmp_path, capsys):
    with pytest.raises(ConfigError, match="phones='two' .* choose one of single, per_subject, unseen"):
        simulate_dataset(tmp_path / "x", preset="tiny", phones="two")
    assert not (tmp_path / "x").exists()
    from idol_lightning.cli.data import main

    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--preset", "tiny", "--out", str(tmp_path / "y"), "--phones", "two"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "choose one of single, per_subject, unseen" in err


def test_cli_writes_the_phones_it_is_asked_for(tmp_path):
    from idol_lightning.cli.data import main

    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--preset", "tiny", "--out", str(tmp_path / "per"), "--phones", "per_subject"])
    assert exit_info.value.code == 0
    description = json.loads((tmp_path / "per" / SIMULATION_FILE).read_text())
    assert description["phones"] == "per_subject"
    assert all("phone" in r for r in description["recordings"].values())


def test_config_names_the_root_after_its_phones(tmp_path):
    from conftest import compose

    assert compose("train", [], tmp_path).data.root.endswith("/data/sim-mini-seed0")
    cfg = compose("train", ["data.simulate.phones=unseen"], tmp_path)
    assert cfg.data.root.endswith("/data/sim-mini-seed0-phones_unseen") and cfg.data.simulate.phones == "unseen"


def test_train_with_a_bad_phone_mode_is_one_line(tmp_path):
    env = {**os.environ, "WANDB_MODE": "disabled", "IDOL_ROOT": str(tmp_path), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "train.py"), "+debug=fast_dev_run", "data.simulate.preset=tiny",
                           "data.simulate.phones=two"], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2 and "Traceback" not in out, out[-3000:]
    errors = [line for line in out.splitlines() if "error" in line.lower()]
    assert errors and "phones='two'" in errors[0] and "per_subject" in errors[0], out[-3000:]
