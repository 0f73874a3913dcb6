# One training batch, one validation and one test batch: checks the whole loop in seconds.
# @package _global_
defaults:
  - override /logger: none
trainer:
  fast_dev_run: true
  max_epochs: 1
