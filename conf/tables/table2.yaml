# Table 2 (paper): position error in building 1, known vs unknown subjects, one model trained in building 1.
name: table2
title: "Table 2: position error (m), building 1, known vs unknown subjects"
columns:
  - {label: known, building: 1, split: known}
  - {label: unknown, building: 1, split: unknown}
# The paper's rows (the baselines on the phone API's orientation), IDOL on all three orientation sources, and IDOL
# fine-tuned end to end (idol_joint: its runs under <position runs>/idol_joint/, make's cell/<POS>/idol_joint/b1)
# beside the two-stage pipeline it starts from (idol_learned).
methods: [pdr, ionet_api, ronin_lstm_api, ronin_tcn_api, ronin_resnet_api, tlio_api, idol_api, idol_learned, idol_ground_truth,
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
  pdr: {known: [26.98, 16.49, 2.26], unknown: [24.29, 12.65, 2.77]}
  ionet_api: {known: [33.42, 22.97, 2.47], unknown: [31.28, 24.04, 2.29]}
  ronin_lstm_api: {known: [18.62, 7.02, 0.53], unknown: [18.17, 6.51, 0.51]}
  ronin_tcn_api: {known: [12.00, 6.41, 0.48], unknown: [13.41, 5.82, 0.48]}
  ronin_resnet_api: {known: [9.03, 6.43, 0.56], unknown: [12.07, 5.95, 0.49]}
  tlio_api: {known: [4.62, 2.52, 0.31], unknown: [6.34, 4.22, 0.46]}
  idol_learned: {known: [4.39, 2.14, 0.30], unknown: [5.65, 2.61, 0.38]}
  idol_joint: {known: [4.39, 2.14, 0.30], unknown: [5.65, 2.61, 0.38]}   # the paper's IDOL is its end-to-end model: the same row
