# @package _global_
# Table 1 baseline: the Brossard et al. 2020 gyro denoiser trained and tested in one building
# (building=b1|b2|b3). Windows of 1000 samples (10 s): well beyond its 511-sample receptive field.
#   python train.py -m +experiment=table1_brossard building=b1,b2,b3
defaults:
  - override /building: b1
  - override /subjects: known
  - override /model: gyro_denoiser
  - override /task: gyro_denoising
task_name: table1_brossard
tags: [brossard, table1]
data:
  window: 1000
  stride: 500
