"""Simulate a whole IDOL-like dataset: motion → sensors → phone API filter → ground truth → files.

Frames of what is written (the IDOL conventions, ``idol_layout``): the shared world frame (z up) is
each building's frame rotated by ``BUILDING_YAW`` about z; positions are shifted so that every
recording starts at x-y (0, 0) (the shift is kept in ``simulation.json`` as ``origin_xy``).
``orient*`` is the rig's orientation, ``q_world_rig = q_world_phone ⊗ q(R_STENCIL_PHONE)⁻¹``; the
ground truth carries the rig's own error (low-pass, ≈1.5° RMS orientation, ≈10 cm RMS position).
``simulation.json`` at the root records the preset, seed and per-recording sensor parameters
(hard/soft iron, API frame) so that the realism report can compare against the truth; with
per-subject phones (``phones``, :mod:`~idol_lightning.data.simulator.phones`) also the phone mode and
each recording's phone (model name and parameters); with the ``realistic`` API
(:mod:`~idol_lightning.data.simulator.api_realistic`) also ``api_model`` and, per recording, how
often the OS re-learnt its hard-iron estimate and its last value.
"""
from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.idol_layout import (
    ACC_SIGN_COREMOTION, API_ORIENT, BUILDINGS, GT_ORIENT, GT_POS, PHONE_ACC, PHONE_GYR, PHONE_MAG,
    R_STENCIL_PHONE, RIG_ACC, RIG_GYR, SPLITS, STANDARD_GRAVITY, TIMESTAMP,
)
from idol_lightning.data.simulator.api_filter import api_orientation, check_api_model
from idol_lightning.data.simulator.api_realistic import START_HARD_IRON_ERROR_UT, realistic_api_orientation
from idol_lightning.data.simulator.buildings import FIELD_MODELS, NORTH_MODES, SITE_FIELDS, Building, make_building
from idol_lightning.data.simulator.carrying import Carry, check_carry, draw_carry
from idol_lightning.data.simulator.motion import DT, RATE, simulate_motion
from idol_lightning.data.simulator.noise import smooth_noise
from idol_lightning.data.simulator.phones import Phone, check_phone_mode, make_phones
from idol_lightning.data.simulator.presets import get_preset
from idol_lightning.data.simulator.sensors import RIG_IMU, imu_readings, magnetometer_readings, resampled_from
from idol_lightning.data.simulator.subjects import Subject, make_subjects, subject_pool
from idol_lightning.data.simulator.writer import folder_path, write_metadata, write_recording
from idol_lightning.geometry.quaternion import from_rotmat, from_rotvec, from_yaw, normalize, quat_conj, quat_mul

SIMULATION_FILE = "simulation.json"
EPOCH0 = 1_580_720_400.0  # s, 2020-02-03 09:00 UTC: the first recording's start
GT_ORIENT_RMS = np.deg2rad(1.5)  # rad, rig orientation error (all axes together)
GT_POS_RMS = 0.10  # m, rig position error (all axes together)
TIMESTAMP_JITTER = 2e-4  # s, ± logging jitter of the timestamps
API_HARD_IRON_ERROR = 2.0  # µT per axis, residual of the phone's own hard-iron calibration
HARD_IRON_DRIFT = 3.0  # µT per axis, change of the phone's hard iron between recordings


def stencil_phone_quaternion() -> np.ndarray:
    """``q(R_STENCIL_PHONE)`` after projecting the published matrix onto SO(3) (SVD)."""
    u, _, vt = np.linalg.svd(R_STENCIL_PHONE)
    r = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return from_rotmat(r)


def simulate_recording(building: Building, subject: Subject, duration: float, rng: np.random.Generator,
                       phone: Phone, t0: float, calibration_s: float = 0.0, api: str = "vqf",
                       carry: Optional[Carry] = None) -> tuple[dict, dict]:
    """One recording with ``phone``: ``(columns, record)`` with the IDOL columns and a JSON-ready description.

    ``api`` (:data:`~idol_lightning.data.simulator.api_filter.API_MODELS`) chooses the phone's own
    orientation estimate; it draws as many numbers from ``rng`` as ``vqf`` does, so every other column
    is the same for both. ``carry``: how the phone is carried during the walk (None: texting;
    :func:`~idol_lightning.data.simulator.motion.simulate_motion`)."""
    motion = simulate_motion(building, subject, duration, rng, calibration_s, carry)
    n = len(motion.t)
    magnetometer = dataclasses.replace(phone.magnetometer,
                                       hard_iron=phone.magnetometer.hard_iron + rng.normal(0.0, HARD_IRON_DRIFT, 3))
    acc, gyr = phone.imu_readings(motion.specific_force, motion.omega, rng)
    mag = resampled_from(magnetometer_readings(motion.q, building.field(motion.p), magnetometer, rng), phone.mag_rate)
    if api == "vqf":
        hard_iron_estimate = magnetometer.hard_iron + rng.normal(0.0, API_HARD_IRON_ERROR, 3)
        api_yaw = float(rng.uniform(-np.pi, np.pi))
        q_api = api_orientation(gyr, acc, mag, hard_iron_estimate, api_yaw)
    else:  # realistic: the OS's stored estimate, re-learnt during the recording
        hard_iron_estimate = magnetometer.hard_iron + rng.normal(0.0, START_HARD_IRON_ERROR_UT, 3)
        api_yaw = float(rng.uniform(-np.pi, np.pi))
        q_api, os_hard_iron = realistic_api_orientation(gyr, acc, mag, hard_iron_estimate, api_yaw)

    q_sp = stencil_phone_quaternion()
    r_sp = R_STENCIL_PHONE
    rig_acc, rig_gyr = imu_readings(motion.specific_force @ r_sp.T, motion.omega @ r_sp.T, RIG_IMU, rng)

    q_world_phone = quat_mul(from_yaw(np.array(building.yaw)), motion.q)
    gt_error = GT_ORIENT_RMS / np.sqrt(3.0) * smooth_noise(rng, n, 1.0 * RATE, 3)
    q_rig = normalize(quat_mul(quat_mul(q_world_phone, from_rotvec(gt_error)), quat_conj(q_sp)))
    p_world = building.to_world(motion.p) + GT_POS_RMS / np.sqrt(3.0) * smooth_noise(rng, n, 1.5 * RATE, 3)
    origin = p_world[0, :2].copy()
    p_world[:, :2] -= origin

    t = t0 + np.arange(n) * DT + rng.uniform(-TIMESTAMP_JITTER, TIMESTAMP_JITTER, n)
    columns = {TIMESTAMP: t}
    columns.update(zip(GT_ORIENT, q_rig.T))
    columns.update(zip(GT_POS, p_world.T))
    columns.update(zip(API_ORIENT, q_api.T))
    columns.update(zip(PHONE_ACC, (acc / (ACC_SIGN_COREMOTION * STANDARD_GRAVITY)).T))
    columns.update(zip(PHONE_GYR, gyr.T))
    columns.update(zip(PHONE_MAG, mag.T))
    columns.update(zip(RIG_ACC, rig_acc.T))
    columns.update(zip(RIG_GYR, rig_gyr.T))
    calibration = None if motion.calibration is None else [t0 + motion.calibration[0], t0 + motion.calibration[1]]
    record = {
        "subject": subject.subject_id,
        "duration_s": float(n * DT),
        "origin_xy": origin.tolist(),
        "calibration": calibration,
        "walking": [t0 + motion.walking[0], t0 + motion.walking[1]],
        "hard_iron": magnetometer.hard_iron.tolist(),
        "soft_iron": magnetometer.soft_iron.tolist(),
        "api_hard_iron_estimate": hard_iron_estimate.tolist(),
        "api_frame_yaw": api_yaw,
    }
    if carry is not None:  # texting: the record written before carrying modes could be chosen
        record["carry"] = carry.to_dict()
    if api != "vqf":  # vqf: the record written before API models could be chosen
        record["api_hard_iron_relearnt"] = int(np.count_nonzero(np.any(np.diff(os_hard_iron, axis=0) != 0.0, axis=1)))
        record["api_hard_iron_final"] = os_hard_iron[-1].tolist()
    return columns, record


def _prepare_output(out_dir: Path) -> None:
    """Create ``out_dir``; replace a previous simulation there, refuse to mix with other files."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if (out_dir / SIMULATION_FILE).exists():
        for b in BUILDINGS:
            shutil.rmtree(out_dir / f"building{b}", ignore_errors=True)
        (out_dir / SIMULATION_FILE).unlink()
    elif any(out_dir.iterdir()):
        raise FileExistsError(f"{out_dir}: not empty and not a previous simulation (no {SIMULATION_FILE}); "
                              "choose an empty folder")


def simulate_dataset(out_dir: Path, preset: str = "mini", seed: int = 0, phones: str = "single",
                     field: str = "dipoles", api: str = "vqf", site: str = "default", north: str = "random",
                     carry: str = "texting") -> dict:
    """Write a simulated dataset in the IDOL layout to ``out_dir``; returns a summary.

    ``phones`` (:data:`~idol_lightning.data.simulator.phones.PHONE_MODES`): ``"single"`` one phone
    records everything (the files are those written before phones could be chosen); ``"per_subject"``
    each subject carries a phone unit of a model drawn from all models; ``"unseen"`` the unknown
    subjects' phones are of models no known subject carries (a cross-device test). Motion, buildings
    and noise draws do not depend on ``phones``. ``field``
    (:data:`~idol_lightning.data.simulator.buildings.FIELD_MODELS`): the buildings' magnetic field,
    ``"dipoles"`` (the default: the files written before field models could be chosen) or
    ``"structural"`` (slabs, columns, beams and conduits; docs/data.md). ``api``
    (:data:`~idol_lightning.data.simulator.api_filter.API_MODELS`): the phone's own orientation,
    ``"vqf"`` (the default: the files written before API models could be chosen) or ``"realistic"``
    (an Android-like OS hard-iron estimate and fusion; docs/data.md); only ``iphoneOrient*`` and the
    records differ. ``site`` (:data:`~idol_lightning.data.simulator.buildings.SITE_FIELDS`): the range
    each building's Earth field is drawn from, ``"default"`` (the files written before sites could be
    chosen) or ``"tyrex_room"`` (the Tyrex recordings' room, 40–45 µT, 55–61°). ``north``
    (:data:`~idol_lightning.data.simulator.buildings.NORTH_MODES`): ``"random"`` (the default: magnetic
    north at a random heading per building, the files written before north could be chosen) or
    ``"enu"`` (north along +y of the shared world frame, as in the Tyrex and Android worlds).
    ``carry`` (:data:`~idol_lightning.data.simulator.carrying.CARRY_MODES`): how the phone is carried
    during the walk, ``"texting"`` (the default: screen up in front, the files written before carrying
    modes could be chosen), one pose for all, or ``"mixed"`` (each recording draws one of the Tyrex
    motions from its own stream, ``SeedSequence([seed, 10, b, split, i])``). Same
    ``(preset, seed, phones, field, api, site, north, carry)`` → byte-identical files. The summary holds the number of files, hours per ``building{b}`` and split, total hours
    and the seconds taken. Torch runs single-threaded meanwhile (its per-call threading costs more
    than it gains on these elementwise operations).
    """
    check_phone_mode(phones)
    if field not in FIELD_MODELS:
        raise ConfigError(f"field={field!r} (data.simulate.field, idol-data simulate --field) is not a building "
                          f"field model; choose one of {', '.join(FIELD_MODELS)}")
    check_api_model(api)
    if site not in SITE_FIELDS:
        raise ConfigError(f"site={site!r} (data.simulate.site, idol-data simulate --site) is not a site field; "
                          f"choose one of {', '.join(SITE_FIELDS)}")
    if north not in NORTH_MODES:
        raise ConfigError(f"north={north!r} (data.simulate.north, idol-data simulate --north) is not a north "
                          f"mode; choose one of {', '.join(NORTH_MODES)}")
    check_carry(carry)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _simulate_dataset(Path(out_dir), preset, seed, phones, field, api, site, north, carry)
    finally:
        torch.set_num_threads(threads)


def simulate_if_absent(out_dir: Path, preset: str = "mini", seed: int = 0, phones: str = "single",
                       field: str = "dipoles", api: str = "vqf", site: str = "default", north: str = "random",
                       carry: str = "texting") -> Optional[dict]:
    """:func:`simulate_dataset` into ``out_dir`` unless it already holds files; returns the summary, or
    None when nothing was simulated.

    Safe when several processes start at once on the same ``out_dir`` (``make -j`` trainings on a fresh
    checkout): each simulates into a private sibling folder and renames it into place, so ``out_dir``
    only ever appears complete; a process that finds it already renamed by another discards its own
    copy (the simulation is deterministic in its options, ``preset`` to ``carry``: the copies
    are the same data)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and any(out_dir.iterdir()):
        return None
    partial = out_dir.with_name(f".{out_dir.name}.partial-{os.getpid()}")
    shutil.rmtree(partial, ignore_errors=True)
    try:
        summary = simulate_dataset(partial, preset=preset, seed=seed, phones=phones, field=field, api=api, site=site,
                                   north=north, carry=carry)
        try:
            os.rename(partial, out_dir)  # atomic; replaces an empty out_dir, fails on a complete one
        except OSError:
            if not (out_dir.exists() and any(out_dir.iterdir())):
                raise
            return None
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    return {**summary, "out_dir": str(out_dir)}


def _simulate_dataset(out_dir: Path, preset: str, seed: int, phones: str, field: str, api: str, site: str,
                      north: str, carry: str) -> dict:
    start = time.perf_counter()
    spec = get_preset(preset)
    _prepare_output(out_dir)
    subjects = make_subjects(seed)
    subject_phones = make_phones(seed, phones)
    buildings: dict[int, Building] = {}
    records: dict[str, dict] = {}
    hours: dict[str, dict[str, float]] = {}
    for b, split in spec.folders:
        building = buildings[b] = make_building(b, seed, field, site, north)
        rng = np.random.default_rng(np.random.SeedSequence([seed, 3, b, SPLITS.index(split)]))
        pool = subject_pool(split)
        n_files = spec.files[(b, split)]
        order = rng.permutation(np.resize(pool, n_files))
        # Stratified lengths: spread over the preset's range, so folder totals stay near n × mean.
        lo, hi = spec.duration_s
        durations = lo + (hi - lo) * (rng.permutation(n_files) + rng.uniform(size=n_files)) / n_files
        folder = folder_path(out_dir, b, split)
        metadata = {}
        folder_hours = hours.setdefault(f"building{b}", {})
        folder_hours[split] = 0.0
        for i, (sid, duration) in enumerate(zip(order, durations)):
            file_rng = np.random.default_rng(np.random.SeedSequence([seed, 3, b, SPLITS.index(split), i + 1]))
            calibration_s = spec.calibration_s if (len(records) % 3 == 0) else 0.0
            t0 = EPOCH0 + 3600.0 * len(records) + float(file_rng.uniform(0.0, 600.0))
            pose = draw_carry(carry, np.random.default_rng(np.random.SeedSequence([seed, 10, b, SPLITS.index(split), i])))
            columns, record = simulate_recording(building, subjects[int(sid)], float(duration), file_rng,
                                                 subject_phones[int(sid)], t0, calibration_s, api, pose)
            if phones != "single":  # single: the records written before phones could be chosen
                record["phone"] = subject_phones[int(sid)].to_dict()
            write_recording(folder / f"{i}.feather", columns)
            metadata[str(i)] = (int(sid), record["calibration"])
            records[f"building{b}/{split}/{i}"] = record
            folder_hours[split] += record["duration_s"] / 3600.0
        write_metadata(folder, metadata)
    description = {
        "generator": "idol_lightning.data.simulator",
        "preset": spec.name,
        "seed": seed,
        "buildings": {f"building{b}": {"yaw": bd.yaw, "extent_m": list(bd.extent), "corridor_length_m": bd.corridor_length,
                                       "earth_field_uT": bd.earth_field.tolist()} for b, bd in buildings.items()},
        "recordings": records,
    }
    if phones != "single":
        description["phones"] = phones
    if field != "dipoles":  # dipoles: the description written before field models could be chosen
        description["field_model"] = field
    if api != "vqf":  # vqf: the description written before API models could be chosen
        description["api_model"] = api
    if site != "default":  # default: the description written before sites could be chosen
        description["site"] = site
    if north != "random":  # random: the description written before north could be chosen
        description["north"] = north
    if carry != "texting":  # texting: the description written before carrying modes could be chosen
        description["carry"] = carry
    (out_dir / SIMULATION_FILE).write_text(json.dumps(description, indent=1) + "\n")
    return {
        "out_dir": str(out_dir),
        "preset": spec.name,
        "seed": seed,
        "phones": phones,
        "field": field,
        "api": api,
        "site": site,
        "north": north,
        "carry": carry,
        "files": len(records),
        "hours": hours,
        "total_hours": float(sum(sum(h.values()) for h in hours.values())),
        "seconds": time.perf_counter() - start,
    }
