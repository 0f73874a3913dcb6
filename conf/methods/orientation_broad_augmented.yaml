# The methods of conf/tables/broad_augmented.yaml: the rows of conf/methods/orientation.yaml that the
# table compares (copied unchanged, since a methods config is one plain YAML file; a test keeps them
# equal to the originals), plus OrientNet trained with augmentation (+experiment=orientnet_broad_augmented,
# its runs in the folder orientnet_augmented beside the table's OrientNet runs), alone and with the EKF.
vqf:
  _target_: idol_lightning.evaluation.orientation_methods.ClassicalMethod
  filter: vqf
  calibration: auto
  params:
    offline: false       # the causal filter, as on a phone
    tauAcc: 3.0          # s
    tauMag: 9.0          # s
    motionBiasEstEnabled: true
    restBiasEstEnabled: true
    magDistRejectionEnabled: true
madgwick:
  _target_: idol_lightning.evaluation.orientation_methods.ClassicalMethod
  filter: madgwick
  calibration: auto
  params:
    gain: 0.041          # β (rad/s), Madgwick's MARG value
orientnet: &orientnet
  _target_: idol_lightning.evaluation.orientation_methods.OrientNetMethod
  checkpoint: null
# Table 1's "OrientNet + EKF" row: variant and numbers chosen on the fit split's validation trajectories.
orientnet_ekf_chosen: &orientnet_ekf_chosen
  _target_: idol_lightning.evaluation.orientation_methods.OrientNetEkfChoiceMethod
  checkpoint: null
  variants:              # null: the paper's EKF; else GyroBiasEKF (filters/gyro_bias_ekf.py)
    paper: null          # no bias state, no gate
    gate99:   {bias_walk: 0.0, bias_sigma: 0.0, gate: 11.34}      # no bias state; soft gate at χ²₃ 99 %
    gate999:  {bias_walk: 0.0, bias_sigma: 0.0, gate: 16.27}      # no bias state; χ²₃ 99.9 %
    bias:     {bias_walk: 1.0e-10, bias_sigma: 0.02, gate: null}  # bias state ((rad/s)² per step, rad/s), no gate
    bias_gate99:  {bias_walk: 1.0e-10, bias_sigma: 0.02, gate: 11.34}
    bias_gate999: {bias_walk: 1.0e-10, bias_sigma: 0.02, gate: 16.27}
  tune:
    q_scale: [5.0e-3, 1.0e-3, 1.0e-4, 1.0e-5, 1.0e-6, 1.0e-7, 1.0e-8, 1.0e-9]   # rad² per step
    r_scale: [1.0, 3.0, 10.0, 30.0, 100.0, 1000.0]
  calibrate_sigma: true
orientnet_augmented:           # +experiment=orientnet_broad_augmented: yaw + time-warp augmentation
  <<: *orientnet
  runs: orientnet_augmented
orientnet_ekf_chosen_augmented:
  <<: *orientnet_ekf_chosen
  runs: orientnet_augmented
