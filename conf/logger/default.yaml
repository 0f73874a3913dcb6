# W&B (offline) and CSV together.
defaults:
  - wandb
  - csv
