# @package _global_
# Table 1 baseline: the Brossard et al. 2020 gyro denoiser trained and tested in one building
# (building=b1|b2|b3). Windows of 1000 samples (10 s) with stride 500: well beyond its receptive
# field of 511 samples.
#   python train.py -m +experiment=table1_brossard building=b1,b2,b3 data.simulate.preset=mini
# Epochs: mini b1 gives 376 windows, 6 batches of 64 per epoch (~3.5 s on 2 free cores); the
# increment loss still falls slowly after 14 epochs, so 60 epochs (360 steps, ~3.5 min in b1, less
# in b2/b3). The paper's own optimiser (AdamW, lr 0.01, weight decay 0.1,
# conf/task/gyro_denoising.yaml) is kept.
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
  batch_size: 64
trainer:
  max_epochs: 60
