# Augmentation on BROAD (issue 12): OrientNet trained from scratch on the BROAD fit trials
# (+experiment=orientnet_broad, outputs/broad/orientnet) against the same trained with every training
# window turned about the vertical with the building and time-warped (+experiment=orientnet_broad_augmented,
# outputs/broad/orientnet_augmented), both alone and with Table 1's EKF, and VQF, on the same test trials.
#   make broad-augmented
name: broad_augmented
title: "BROAD: OrientNet from scratch without and with yaw + time-warp augmentation, orientation error (rad)"
kind: orientation
runs: [orientnet]
columns: runs
methods: [vqf, madgwick, orientnet, orientnet_augmented, orientnet_ekf_chosen, orientnet_ekf_chosen_augmented]
methods_config: methods/orientation.yaml
metrics: [orient_rmse]
checkpoint: best
pooled: false
diagnostics: false
cross_building: false
wandb: true
torch_threads: 1
