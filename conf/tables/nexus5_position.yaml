# Real phones, position (issue 22): Table 2 on the Tyrex LG Nexus 5 recordings (Michel et al. 2018;
# docs/real_phones.md). Every position net trained on train/ (20 trials, building1/train) with the
# ground-truth orientation, as in Tables 2–4, at the mini budget (the data are about as long as mini's
# building 1), then run on known/ and unknown/ with the phone's rotation vector (api), the learned
# orientation (make nexus5's OrientNet + the EKF chosen on the position run's validation trials of
# train/) and the ground-truth orientation. The room is about 6 × 6 m and a file is one piece of a trial
# (≤ 2 min): T-RTE's 1-min window covers most of a file; read D-RTE (per metre walked) for drift, and
# every row against `stationary` (the estimate never leaves the start: ATE the subject's distance from it,
# D-RTE about 1 m per metre).
#   make nexus5-position   (trains the three runs where they have not completed, then this table)
#   idol-eval table --spec conf/tables/nexus5_position.yaml --position-runs outputs/nexus5/position \
#       --orientation-runs outputs/nexus5/orientnet_scratch --out outputs/nexus5/position/table
name: nexus5_position
title: "Tyrex LG Nexus 5: position error (m) on known/ and unknown/, by carrying mode"
columns:
  - {label: known, building: 1, split: known}
  - {label: unknown, building: 1, split: unknown}
methods: [stationary, pdr, pdr_learned, pdr_ground_truth, ronin_resnet_api, ronin_resnet_learned, ronin_resnet_ground_truth,
          tlio_api, tlio_learned, tlio_ground_truth, idol_api, idol_learned, idol_ground_truth]
# The carrying mode, from the metadata source (e.g. Jakob_Nexus5_NoDist_FrontPocket); the first match wins,
# so RunningPocket is Running.
groups:
  Running: _Running
  Pocket: Pocket
  Swinging: _Swinging
  Hand: _(Texting|AR|Phoning)$
figure_methods: [idol_learned, tlio_api, ronin_resnet_api, pdr]
checkpoint: last
wandb: true
metrics: [ate, t_rte, d_rte, orient_rmse]   # orient_rmse: the orientation the method used (rad)
