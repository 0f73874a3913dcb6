# @package _global_
# Paper scale: the 20 h simulator preset (or data=idol data.root=...), 20 epochs, batch 64, on a GPU.
#   python train.py +experiment=orientnet_paper trainer=gpu
defaults:
  - override /building: b1
  - override /subjects: known
task_name: orientnet_paper
tags: [orientnet, paper]
data:
  simulate:
    preset: paper
  window: 1000
  stride: 500
  num_workers: 4
trainer:
  max_epochs: 20
