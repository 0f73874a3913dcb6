"""Prediction files (one format for every method) and the scorer that turns them into metrics."""
from idol_lightning.evaluation.predictions import (
    Prediction,
    prediction_path,
    read_prediction,
    resample_prediction,
    write_prediction,
)
from idol_lightning.evaluation.scorer import ALIGN_MODES, group_of, score, score_command, write_report

__all__ = [
    "ALIGN_MODES", "Prediction", "group_of", "prediction_path", "read_prediction", "resample_prediction",
    "score", "score_command", "write_prediction", "write_report",
]
