"""Write each test trajectory's estimate in the prediction format (``evaluation.predictions``)."""
from __future__ import annotations

from pathlib import Path

import lightning as L

from idol_lightning.evaluation.predictions import write_prediction


class PredictionWriter(L.Callback):
    """On every test batch, write ``<output_dir>/<trajectory name>.feather``.

    Test steps return ``{"name", "t" (N,), "q" (N, 4)?, "pos" (N, 2)?, "cov" (N, 3, 3)?}``.
    """

    def __init__(self, output_dir: str) -> None:
        self.output_dir = Path(output_dir)

    def on_test_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0) -> None:
        if not outputs:
            return
        path = self.output_dir / f"{outputs['name']}.feather"
        path.parent.mkdir(parents=True, exist_ok=True)

        def numpy(key):
            value = outputs.get(key)
            return None if value is None else value.double().cpu().numpy()

        write_prediction(path, numpy("t"), pos=numpy("pos"), q=numpy("q"), cov=numpy("cov"))
