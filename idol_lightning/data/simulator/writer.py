"""Write simulated recordings in the real IDOL dataset's layout and file conventions (idol_layout)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from idol_lightning.data.idol_layout import ALL_COLUMNS, CALIBRATION_KEY, METADATA_FILE, SUBJECT_KEY


def folder_path(root: Path, building: int, split: str) -> Path:
    """``root/building{b}/{split}``."""
    return Path(root) / f"building{building}" / split


def write_recording(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write one recording as a feather file with exactly the IDOL columns, all float64."""
    missing = [c for c in ALL_COLUMNS if c not in columns]
    extra = [c for c in columns if c not in ALL_COLUMNS]
    if missing or extra:
        raise ValueError(f"{path}: recording columns do not match the IDOL layout (missing {missing}, extra {extra})")
    frame = pd.DataFrame({c: np.asarray(columns[c], dtype=np.float64) for c in ALL_COLUMNS})
    path.parent.mkdir(parents=True, exist_ok=True)
    frame.reset_index(drop=True).to_feather(path)


def write_metadata(folder: Path, entries: dict[str, tuple[int, list[float] | None]]) -> None:
    """Write ``folder/metadata.json``: stem → ``{"subjectID": int, "calibration": false | [t0, t1]}``."""
    data = {stem: {SUBJECT_KEY: int(subject), CALIBRATION_KEY: (False if span is None else [float(s) for s in span])}
            for stem, (subject, span) in sorted(entries.items(), key=lambda kv: int(kv[0]))}
    folder.mkdir(parents=True, exist_ok=True)
    (folder / METADATA_FILE).write_text(json.dumps(data, indent=2) + "\n")
