# Table 3 (paper): position error per building, each building's model trained and tested in it.
name: table3
title: "Table 3: position error (m) per building, separately trained models"
columns:
  - {label: building1, building: 1, split: known}
  - {label: building2, building: 2, split: known}
  - {label: building3, building: 3, split: known}
# The paper's rows (IONet omitted as in the paper; baselines on the phone API's orientation), IDOL on all three sources,
# and IDOL fine-tuned end to end (idol_joint: its runs under <position runs>/idol_joint/, make's
# cell/<POS>/idol_joint/b{1,2,3}) beside the two-stage pipeline it starts from (idol_learned).
methods: [pdr, ronin_lstm_api, ronin_tcn_api, ronin_resnet_api, tlio_api, idol_api, idol_learned, idol_ground_truth,
          idol_joint]
# The final epoch of each position run: on mini, validation is one 3-minute trajectory per building, and
# picking the best epoch on it chose building 1's epoch 8 (mid-curriculum, 1100-sample windows; test ATE
# 8.12 m against 5.39 m for the final epoch, README).
# The trajectory figures (paper Fig. 6): ours, TLIO and the best RoNIN, against the ground truth, same initial pose.
figure_methods: [idol_learned, tlio_api, {best_of: [ronin_lstm_api, ronin_tcn_api, ronin_resnet_api]}, pdr]
checkpoint: last
wandb: true             # the table (a W&B table) and its figures to one W&B run in <out>/wandb, offline
metrics: [ate, t_rte, d_rte, orient_rmse]   # orient_rmse: the orientation the method used (rad)
paper:                   # ATE, T-RTE, D-RTE (m) on the real IDOL data
  pdr: {building1: [25.70, 14.66, 2.50], building2: [21.86, 19.48, 1.66], building3: [12.66, 12.74, 1.09]}
  ronin_lstm_api: {building1: [18.41, 6.78, 0.52], building2: [29.81, 18.67, 0.75], building3: [33.69, 13.14, 0.62]}
  ronin_tcn_api: {building1: [12.67, 6.13, 0.48], building2: [22.52, 13.69, 0.73], building3: [24.79, 12.48, 0.59]}
  ronin_resnet_api: {building1: [10.48, 6.20, 0.53], building2: [35.44, 15.71, 0.49], building3: [14.11, 11.78, 0.60]}
  tlio_api: {building1: [5.44, 3.33, 0.38], building2: [8.69, 8.86, 0.33], building3: [6.88, 6.68, 0.34]}
  idol_learned: {building1: [4.99, 2.37, 0.34], building2: [8.33, 5.97, 0.41], building3: [6.62, 2.86, 0.26]}
  idol_joint: {building1: [4.99, 2.37, 0.34], building2: [8.33, 5.97, 0.41], building3: [6.62, 2.86, 0.26]}   # the paper's IDOL is its end-to-end model: the same row
