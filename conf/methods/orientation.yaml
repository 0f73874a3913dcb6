# Orientation methods of Table 1 (docs/methods.md), run through one evaluation by
# idol_lightning.evaluation.orientation_benchmark. Compose with `+methods=orientation`; each key is
# the method's name in tables and prediction folders. Filter gains are the authors' defaults; tune
# them here (e.g. methods.madgwick.params.gain=0.1).
#
# calibration (classical filters): auto = ellipsoid fit on the trajectory's own calibration
# segment, else the OrientNet checkpoint's calibration (the model's own input; filled in when a
# checkpoint is given), else a fit on the whole trajectory | checkpoint = always the model's |
# none = the readings as they are. No baseline gets a worse calibration than the model.
# checkpoint: null is filled per building by table1(); learned methods without one are skipped.
# align (optional, any method): how its output meets the ground truth's frame; API and classical
# filters default to heading (one heading offset per trajectory, BROAD's convention), the relative
# and learned methods to none; start = one rotation at the first sample (docs/metrics.md) at the first sample.
api:
  _target_: idol_lightning.methods.orientation.ApiMethod
gyro:
  _target_: idol_lightning.methods.orientation.GyroMethod
madgwick:
  _target_: idol_lightning.methods.orientation.ClassicalMethod
  filter: madgwick
  calibration: auto
  params:
    gain: 0.041          # β (rad/s), Madgwick's MARG value
mahony:
  _target_: idol_lightning.methods.orientation.ClassicalMethod
  filter: mahony
  calibration: auto
  params:
    k_p: 1.0             # proportional gain (1/s)
    k_i: 0.3             # integral gain (gyro bias)
vqf:
  _target_: idol_lightning.methods.orientation.ClassicalMethod
  filter: vqf
  calibration: auto
  params:
    offline: false       # the causal filter, as on a phone
    tauAcc: 3.0          # s
    tauMag: 9.0          # s
    motionBiasEstEnabled: true
    restBiasEstEnabled: true
    magDistRejectionEnabled: true
muse:
  _target_: idol_lightning.methods.orientation.ClassicalMethod
  filter: muse
  calibration: auto
  params:
    tau_mag: 1.0         # s, magnetometer correction while moving
    tau_static: 0.2      # s, gravity + magnetometer correction at rest
    static_window: 0.3   # s
    static_acc_tol: 0.3  # m/s²
    static_gyr_tol: 0.15 # rad/s
    init_window: 0.1     # s
    correction_rate_hz: 25.0
brossard:
  _target_: idol_lightning.methods.orientation.BrossardMethod
  checkpoint: null
orientnet: &orientnet
  _target_: idol_lightning.methods.orientation.OrientNetMethod
  checkpoint: null
# The paper's filter at the paper's Q, as the paper specifies it: an ablation of orientnet_ekf_chosen
# (Table 1's OrientNet + EKF); the paper's OrientNet+EKF numbers are shown beside both rows.
orientnet_ekf:
  _target_: idol_lightning.methods.orientation.OrientNetEkfMethod
  checkpoint: null
  q_scale: 0.005         # EKF process noise Q = q_scale·I₃ (rad² per step, paper)
  r_scale: 1.0           # factor on OrientNet's covariance (paper: 1)
  init_sigma: 1.0        # rad, prior σ about OrientNet's first output (the initial state)
# Table 1's "OrientNet + EKF" row: the filter and its numbers chosen together on the fit split's
# validation trajectories (never the test set; docs/methods.md, "How the EKF is chosen"). Every variant
# runs at every (q_scale, r_scale) cell; the lowest validation RMSE wins (the first listed on a tie),
# then σ is calibrated on the same trajectories. The grid holds the grids of the two ablation rows
# below, so its validation RMSE is never above theirs. What was chosen, and every cell's score, go to
# <table>/building<k>/tuning.json and the notes under table1.md.
orientnet_ekf_chosen: &orientnet_ekf_chosen
  _target_: idol_lightning.methods.orientation.OrientNetEkfChoiceMethod
  checkpoint: null
  variants:              # null: the paper's EKF; else GyroBiasEKF (filters/gyro_bias_ekf.py)
    paper: null          # no bias state, no gate
    gate99:   {bias_walk: 0.0, bias_sigma: 0.0, gate: 11.34}      # no bias state; soft gate at χ²₃ 99 %
    gate999:  {bias_walk: 0.0, bias_sigma: 0.0, gate: 16.27}      # no bias state; χ²₃ 99.9 %
    bias:     {bias_walk: 1.0e-10, bias_sigma: 0.02, gate: null}  # bias state ((rad/s)² per step, rad/s), no gate
    bias_gate99:  {bias_walk: 1.0e-10, bias_sigma: 0.02, gate: 11.34}
    bias_gate999: {bias_walk: 1.0e-10, bias_sigma: 0.02, gate: 16.27}
  tune:                  # 48 cells × 6 variants: about 40 s per validation trajectory of 4 min here
    q_scale: [5.0e-3, 1.0e-3, 1.0e-4, 1.0e-5, 1.0e-6, 1.0e-7, 1.0e-8, 1.0e-9]   # rad² per step
    r_scale: [1.0, 3.0, 10.0, 30.0, 100.0, 1000.0]
  calibrate_sigma: true
# Ablations of the row above (each one variant of it, with its own grid), kept to show what each
# choice does.
# Beyond the paper: the same EKF with Q and a scale on OrientNet's covariance chosen by grid search
# on the fit split's validation trajectories (never the test set); the paper chose its Q "based on
# experimentation with our training data". r_scale > 1 allows for OrientNet's errors being
# correlated over seconds where the EKF treats its 100 measurements a second as independent.
# calibrate_sigma: one factor on the state covariance fitted on the same trajectories (|δ|²/tr P averages 1).
orientnet_ekf_tuned:
  _target_: idol_lightning.methods.orientation.OrientNetEkfMethod
  checkpoint: null
  tune:
    q_scale: [5.0e-3, 1.0e-3, 1.0e-4, 1.0e-5, 1.0e-6, 1.0e-7, 1.0e-8]
    r_scale: [1.0, 3.0, 10.0, 30.0, 100.0]
  calibrate_sigma: true
# Beyond the paper: the EKF with the gyro bias as three more states (filters/gyro_bias_ekf.py),
# tuned and calibrated the same way. Without a bias state a phone gyro's turn-on bias (~0.01 rad/s)
# becomes a drift that only OrientNet's measurements can pull back.
orientnet_ekf_bias:
  _target_: idol_lightning.methods.orientation.OrientNetEkfMethod
  checkpoint: null
  gyro_bias:
    bias_walk: 1.0e-10   # (rad/s)² per step
    bias_sigma: 0.02     # rad/s, prior σ per axis
    gate: 16.27          # soft χ² gate on the innovation (χ²₃ 99.9 %): OrientNet's heading excursions
  tune:
    q_scale: [1.0e-6, 1.0e-7, 1.0e-8, 1.0e-9]
    r_scale: [1.0, 10.0, 100.0, 1000.0]
  calibrate_sigma: true
# Beyond the paper: Table 1's EKF choice (the same variants and grid) fed a covariance re-predicted from
# the inputs in place of OrientNet's own (calibration/orientnet_sigma.py): the variance of the network's
# heading and tilt errors (world frame) as a log-linear function of its own σ, the calibrated field's
# magnitude and dip, the motion, and how far q̂ turned against the gyro, fitted first by the Gaussian NLL of
# the true error on the same validation trajectories (never the test set). q̂ is OrientNet's, unchanged.
# Opt-in (not in Table 1's `methods: all`; name it: idol-eval table1 --methods api,vqf,orientnet_ekf_chosen,
# orientnet_ekf_sigma_model ...): it did not beat orientnet_ekf_chosen at paper scale (README).
orientnet_ekf_sigma_model:
  <<: *orientnet_ekf_chosen
  _target_: idol_lightning.methods.orientation.OrientNetEkfSigmaModelMethod
  ridge: 1.0e-3          # L2 penalty on the standardised features' weights
  opt_in: true
# Beyond the paper: Table 1's EKF choice with the accelerometer as a second measurement, of the tilt only
# (filters/gyro_bias_ekf.py, "Accelerometer tilt update"): at steps whose |‖a‖ − g| ≤ accel_gate (m/s²) the
# specific force is read as gravity in the device frame with σ accel_sigma (m/s² per axis), so the tilt comes
# from the accelerometer, as in the phone's own fusion, and the heading from OrientNet. Variants and grid as
# orientnet_ekf_chosen's, every filter with the update at three σ (0.5, 2, 8 m/s²: firm to loose; a walking
# subject's hand moves at about 1–3 m/s²), the choice again on the validation trajectories. Opt-in (name it:
# idol-eval table --methods ...,orientnet_ekf_chosen_accel), not in Table 1's `methods: all`.
orientnet_ekf_chosen_accel:
  <<: *orientnet_ekf_chosen
  variants:
    gate99_accel05:       {bias_walk: 0.0, bias_sigma: 0.0, gate: 11.34, accel_sigma: 0.5, accel_gate: 1.0}
    gate99_accel2:        {bias_walk: 0.0, bias_sigma: 0.0, gate: 11.34, accel_sigma: 2.0, accel_gate: 1.0}
    gate99_accel8:        {bias_walk: 0.0, bias_sigma: 0.0, gate: 11.34, accel_sigma: 8.0, accel_gate: 1.0}
    bias_gate99_accel05:  {bias_walk: 1.0e-10, bias_sigma: 0.02, gate: 11.34, accel_sigma: 0.5, accel_gate: 1.0}
    bias_gate99_accel2:   {bias_walk: 1.0e-10, bias_sigma: 0.02, gate: 11.34, accel_sigma: 2.0, accel_gate: 1.0}
    bias_gate99_accel8:   {bias_walk: 1.0e-10, bias_sigma: 0.02, gate: 11.34, accel_sigma: 8.0, accel_gate: 1.0}
  opt_in: true
# Beyond the paper: a deep ensemble of OrientNets, the column's network and the run of the same building
# under each folder of ensemble_runs beside the table's OrientNet runs (the same experiment with another
# seed, e.g. outputs/table1/paper/orientnet_seed1 beside outputs/table1/paper/orientnet). The measurement
# is the networks' mean orientation with Σ = their own Σ averaged plus their disagreement
# (EnsembleMeasurements). Opt-in: it needs the further trainings (make table1-ensemble).
orientnet_ensemble:
  <<: *orientnet
  _target_: idol_lightning.methods.orientation.OrientNetEnsembleMethod
  ensemble_runs: [orientnet_seed1]
  opt_in: true
orientnet_ekf_chosen_ensemble:   # Table 1's EKF choice (the same variants and grid) on the ensemble's measurement
  <<: *orientnet_ekf_chosen
  _target_: idol_lightning.methods.orientation.OrientNetEkfEnsembleMethod
  ensemble_runs: [orientnet_seed1]
  opt_in: true
# Rows with runs of their own (beyond the paper): OrientNet trained otherwise, its checkpoint the run
# of the column's building under the folder `runs` beside the table's OrientNet runs (e.g.
# outputs/table1/mini/orientnet_magnetometer_off beside outputs/table1/mini/orientnet). Table 1
# (methods: all) leaves them out; the ablation tables name them (conf/tables/ablation_*.yaml).
orientnet_magnetometer_off:    # +experiment=ablation_magnetometer_off: the net sees [a, ω] only
  <<: *orientnet
  runs: orientnet_magnetometer_off
orientnet_ekf_chosen_magnetometer_off:
  <<: *orientnet_ekf_chosen
  runs: orientnet_magnetometer_off
orientnet_tbptt:               # +experiment=table1_orientnet_tbptt: the LSTM state carried across windows
  <<: *orientnet
  runs: orientnet_tbptt
orientnet_ekf_chosen_tbptt:
  <<: *orientnet_ekf_chosen
  runs: orientnet_tbptt
orientnet_finetuned:           # +experiment=orientnet_broad_finetune: pretrained on the simulator, fine-tuned on BROAD
  <<: *orientnet
  runs: orientnet_finetune
orientnet_ekf_chosen_finetuned:
  <<: *orientnet_ekf_chosen
  runs: orientnet_finetune
orientnet_augmented:           # +experiment=orientnet_broad_augmented: trained with yaw + time-warp augmentation
  <<: *orientnet
  runs: orientnet_augmented
orientnet_ekf_chosen_augmented:
  <<: *orientnet_ekf_chosen
  runs: orientnet_augmented
