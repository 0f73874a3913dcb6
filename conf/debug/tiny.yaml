# @package _global_
# The tiny simulator preset, two short epochs and CSV logging: a real run in well under a minute.
defaults:
  - override /logger: csv
data:
  simulate:
    preset: tiny
  batch_size: 16
trainer:
  max_epochs: 2
