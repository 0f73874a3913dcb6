"""Train a configured task: ``python train.py +experiment=orientnet_b1`` (see README)."""
from idol_lightning.cli.train import main

if __name__ == "__main__":
    main()
