"""The package's layers, top to bottom: a module may import from its own layer and the layers below it,
never from one above (``tests/test_layers.py`` walks every import, function-level ones included).

Each entry names top-level modules or packages of :mod:`idol_lightning`; a module not listed here
fails the test, so a new one must be placed.
"""
from __future__ import annotations

LAYERS: tuple[tuple[str, ...], ...] = (
    ("cli",),
    ("pipeline", "evaluation", "callbacks", "deploy"),
    ("methods",),
    ("modules", "inference", "onnx_inference", "runs"),
    ("data", "models", "filters", "calibration", "metrics", "losses", "config_schema", "paths", "loggers", "utils"),
    ("geometry", "layers"),
)
