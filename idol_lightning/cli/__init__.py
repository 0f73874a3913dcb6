"""Command-line entry points: ``idol-train``, ``idol-eval``, ``idol-data``."""
from pathlib import Path

CONFIG_DIR = str(Path(__file__).resolve().parents[2] / "conf")
