"""A table's CSVs and figures logged to one W&B run (offline unless ``WANDB_MODE`` says otherwise)."""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence


def _number(text: str) -> Any:
    """A CSV cell as a float where it is one (an empty cell is None), else the text."""
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def log_to_wandb(out_dir: Path, tables: Sequence[Path], config: Optional[Mapping[str, Any]] = None,
                 name: str = "table1") -> Optional[Path]:
    """Log CSV ``tables`` (W&B tables named by file stem) and every PNG under ``out_dir`` (images,
    keyed by their path) to one W&B run ``<name>-<out_dir name>`` in ``out_dir/wandb``; offline
    unless ``WANDB_MODE`` is set.

    Returns the run's folder, or None when W&B is disabled.
    """
    import os

    import wandb

    mode = os.environ.get("WANDB_MODE", "offline")
    if mode == "disabled":
        return None
    out_dir = Path(out_dir)
    (out_dir / "wandb").mkdir(parents=True, exist_ok=True)
    run = wandb.init(project="idol-lightning", job_type=name, name=f"{name}-{out_dir.name}", dir=str(out_dir),
                     mode=mode, config=dict(config or {}))
    try:
        payload: dict[str, Any] = {}
        for path in tables:
            with Path(path).open(newline="") as f:
                rows = list(csv.reader(f))
            payload[Path(path).stem] = wandb.Table(columns=rows[0], data=[[_number(v) for v in r] for r in rows[1:]])
        for png in sorted(out_dir.rglob("*.png")):
            if "wandb" not in png.relative_to(out_dir).parts:
                payload["figures/" + png.relative_to(out_dir).with_suffix("").as_posix()] = wandb.Image(str(png))
        run.log(payload)
        return Path(run.dir).parent
    finally:
        run.finish()
