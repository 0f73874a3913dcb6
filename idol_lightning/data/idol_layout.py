"""The IDOL dataset's file layout and column conventions (docs/data.md), shared by reader and simulator.

Layout: ``building{1,2,3}/{train,known,unknown}/<N>.feather`` with a ``metadata.json`` per subset
folder mapping each file stem to ``{"subjectID": int, "calibration": "start" | "end" | "none" | bool | null |
[t_start, t_end]}`` (the strings are the published form; docs/data.md).
Only building 1 has ``train/``.
"""
from __future__ import annotations

import numpy as np

STANDARD_GRAVITY = 9.80665  # m/s² per g (CoreMotion's unit)

BUILDINGS = (1, 2, 3)
SPLITS = ("train", "known", "unknown")
METADATA_FILE = "metadata.json"
SUBJECT_KEY = "subjectID"
CALIBRATION_KEY = "calibration"
SOURCE_KEY = "source"  # optional: the recording a file is a piece of (kept on one side of a split)

TIMESTAMP = "timestamp"  # s, Unix epoch
GT_ORIENT = ["orientW", "orientX", "orientY", "orientZ"]  # Stencil rig orientation (rig → world)
GT_POS = ["processedPosX", "processedPosY", "processedPosZ"]  # m, smoothed
API_ORIENT = ["iphoneOrientW", "iphoneOrientX", "iphoneOrientY", "iphoneOrientZ"]  # CoreMotion
PHONE_ACC = ["iphoneAccX", "iphoneAccY", "iphoneAccZ"]  # g, CoreMotion sign (flat: z ≈ -1)
PHONE_GYR = ["iphoneGyroX", "iphoneGyroY", "iphoneGyroZ"]  # rad/s
PHONE_MAG = ["iphoneMagX", "iphoneMagY", "iphoneMagZ"]  # µT, raw (hard-iron offsets)
RIG_ACC = ["stencilAccX", "stencilAccY", "stencilAccZ"]
RIG_GYR = ["stencilGyroX", "stencilGyroY", "stencilGyroZ"]
OPTIONAL_COLUMNS = ["index"]

REQUIRED_COLUMNS = [TIMESTAMP, *GT_ORIENT, *GT_POS, *API_ORIENT, *PHONE_ACC, *PHONE_GYR, *PHONE_MAG]
ALL_COLUMNS = [*REQUIRED_COLUMNS, *RIG_ACC, *RIG_GYR]

# Rotation of the phone frame into the Stencil rig frame, as given by the IDOL authors:
# v_rig = R_STENCIL_PHONE @ v_phone, so q_world_phone = q_world_rig ⊗ q(R_STENCIL_PHONE).
R_STENCIL_PHONE = np.array(
    [
        [-0.999870, 0.006520, -0.014725],
        [-0.006843, -0.999734, 0.022022],
        [-0.014578, 0.022120, 0.999649],
    ]
)

# Rotation (rad, about z) that brought buildings 2 and 3 into the shared world frame.
BUILDING_YAW = {1: 0.0, 2: 1.8510, 3: 0.2822}

# CoreMotion accelerometer: specific force (m/s²) = ACC_SIGN_COREMOTION * STANDARD_GRAVITY * acc (g).
ACC_SIGN_COREMOTION = -1.0
