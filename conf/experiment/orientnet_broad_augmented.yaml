# @package _global_
# OrientNet on BROAD with physics-preserving augmentation of its training windows (issue 12):
# orientnet_broad (same fit and test trials, same epochs) with every training window turned about the
# vertical together with the building by a uniform random angle, the Earth's field fixed, and played
# at a random speed factor in [0.8, 1.25] (log-uniform): idol_lightning/data/orientation_augmentation.py.
# Validation and test are not augmented.
#   python train.py +experiment=orientnet_broad_augmented
#   make broad-augmented    (against orientnet_broad trained from scratch, alone and with the EKF)
defaults:
  - orientnet_broad
task_name: orientnet_broad_augmented
tags: [orientnet, broad, augmented]
data:
  augmentation:
    yaw: true               # turn walk and building by ψ ~ U[0, 2π) about the world z axis
    time_warp: [0.8, 1.25]  # speed factor s (gyro × s, linear acceleration × s², gravity kept)
