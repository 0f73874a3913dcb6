# Real phones (issue 22): the Tyrex LG Nexus 5 recordings (Michel et al. 2018; docs/real_phones.md), OrientNet
# trained from scratch on their train/ folder, every method calibrated per recording (the trials have no
# calibration segments), tested on known/ and unknown/, each split into the undisturbed (NoDist) and
# magnetically disturbed (Dist) trials, scored as the project scores (RMSE over all steps) and in the data
# set README's convention (fitted yaw), so that the rows sit beside its reference table.
#   make nexus5                         (trains the run where it has not completed, then this table)
#   idol-eval table --spec conf/tables/nexus5.yaml --orientnet-runs outputs/nexus5/orientnet_scratch \
#       --out outputs/nexus5/table
name: nexus5
title: "Tyrex LG Nexus 5: orientation error (rad) on known/ and unknown/, NoDist and Dist"
kind: orientation
runs: [orientnet]
columns: runs
# The phone's rotation vector (api), the classical filters, OrientNet and Table 1's OrientNet + EKF (the
# filter chosen on the run's validation trials of train/, never on a test folder).
methods: [api, vqf, madgwick, mahony, muse, orientnet, orientnet_ekf_chosen]
methods_config: methods/orientation.yaml
metrics: [orient_rmse]
# One column per test folder (building1_known, building1_unknown) in place of the run's data.test_splits.
test_splits: [known, unknown]
# The trials' magnetic condition, from the metadata source (e.g. Jakob_Nexus5_NoDist_Texting).
groups:
  NoDist: _NoDist_
  Dist: _Dist_
fitted_yaw: true         # the README's convention: one yaw per file fitted on samples 500-1000, mean over files
tuning_minutes: null     # the EKF choice on every validation trial (10 files, 7.8 min)
checkpoint: best         # the run's best validation epoch (status.json's checkpoint)
pooled: false            # known/ and unknown/ are reported apart, as the README does
diagnostics: false
cross_building: false
wandb: true
torch_threads: 1
