"""Evaluate a checkpoint: ``python eval.py ckpt_path=.../last.ckpt``, or ``python eval.py score ...``."""
from idol_lightning.cli.evaluate import main

if __name__ == "__main__":
    main()
