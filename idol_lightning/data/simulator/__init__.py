"""Physically grounded IDOL-like data simulator (docs/data.md).

Entry points: :func:`simulate_dataset` writes a dataset in the real IDOL layout (:func:`simulate_if_absent`:
once, safe for processes that start together), and
:func:`realism_report` measures and plots how realistic one is.
"""
from idol_lightning.data.simulator.dataset import (SIMULATION_FILE, simulate_dataset, simulate_if_absent,
                                                  simulate_recording)
from idol_lightning.data.simulator.figures import realism_report
from idol_lightning.data.simulator.presets import PRESETS, get_preset

__all__ = ["PRESETS", "SIMULATION_FILE", "get_preset", "realism_report", "simulate_dataset", "simulate_if_absent",
           "simulate_recording"]
