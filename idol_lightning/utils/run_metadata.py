"""Metadata written into every run folder: seed, config, code version, data fingerprint."""
from __future__ import annotations

import hashlib
import json
import platform
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

from omegaconf import DictConfig, OmegaConf


def data_fingerprint(root: Path) -> str:
    """SHA-1 over the relative path and size of every data file and each metadata file's bytes.

    Cheap (no full read of the data) and changes whenever a file is added, removed, resized or
    relabelled.
    """
    root = Path(root)
    digest = hashlib.sha1()
    if not root.exists():
        return "missing"
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        rel = path.relative_to(root).as_posix()
        digest.update(f"{rel}:{path.stat().st_size}\n".encode())
        if path.suffix == ".json":
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).parent)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=5, cwd=Path(__file__).parent).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"


def write_run_metadata(cfg: DictConfig, output_dir: Path, data_root: Path | None) -> dict:
    """Write ``config.yaml`` (resolved) and ``run_metadata.json`` into ``output_dir``."""
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    (output_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    meta = {
        "created": datetime.now(timezone.utc).isoformat(),
        "seed": cfg.get("seed"),
        "task_name": cfg.get("task_name"),
        "git_commit": _git_commit(),
        "command": sys.argv,
        "python": platform.python_version(),
        "data_root": str(data_root) if data_root else None,
        "data_fingerprint": data_fingerprint(data_root) if data_root else None,
    }
    (output_dir / "run_metadata.json").write_text(json.dumps(meta, indent=2))
    return meta
