# @package _global_
# One training batch, one validation and one test batch: checks the whole loop in seconds.
defaults:
  - override /logger: none
trainer:
  fast_dev_run: true
  max_epochs: 1
callbacks:
  lr_monitor: null   # needs a logger
